// Internal to db/: the queue of a group commit, shared by the engines.
//
// Concurrent writes queue themselves. The first one to find no group
// running leads: it takes the oldest queued writes (itself among them, up to
// a bound), runs them as one group on its own thread (the engine's
// run_group: one transaction, one flush), hands the lead to the oldest write
// still queued, and only then wakes the writers of its group, each with its
// outcome. While one group runs the next one queues up, so a group's size
// follows the load: 1 when writes come one at a time.
//
// Each write has its own lock and condition, so that the end of a group
// wakes exactly its writers and the next leader (one condition for all woke
// every waiting writer, the next group's too, to fight over one mutex).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <mutex>
#include <vector>

#include "core/status.h"
#include "db/store.h"

namespace handclasp::db::internal {

// One write of a group. Engines derive their write (the body, its result)
// from it; it lives on its writer's stack until WriteQueue::Submit returns.
struct PendingWrite {
  enum class State { kQueued, kLead, kDone };
  Status outcome;  // set by the group's leader
  std::mutex mu;
  std::condition_variable cv;
  State state = State::kQueued;  // guarded by mu
};

// What the groups carried, for Store::GetWriteStats. Safe from several
// leaders at once (PostgreSQL runs one group per cell concurrently).
class GroupCounters {
 public:
  // One transaction that carried `writes` writes.
  void Count(int64_t writes) {
    ++transactions_;
    writes_ += writes;
    int64_t largest = largest_.load();
    while (writes > largest && !largest_.compare_exchange_weak(largest, writes)) {
    }
  }
  // Transactions that carried writes already counted (a group run again).
  void CountTransactions(int64_t transactions) { transactions_ += transactions; }
  // transactions, writes and largest_group of `stats`.
  void Fill(WriteStats* stats) const {
    stats->transactions = transactions_.load();
    stats->writes = writes_.load();
    stats->largest_group = largest_.load();
  }

 private:
  std::atomic<int64_t> transactions_{0};
  std::atomic<int64_t> writes_{0};
  std::atomic<int64_t> largest_{0};
};

// W derives from PendingWrite.
template <typename W>
class WriteQueue {
 public:
  // Queues `write` and returns its outcome once its group has run.
  // run_group(const std::vector<W*>&) runs a group on the leader's thread and
  // sets the outcome of each of its writes; groups run one at a time.
  template <typename RunGroup>
  Status Submit(W* write, size_t max_group, RunGroup&& run_group) {
    bool lead = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      queue_.push_back(write);
      if (!leader_) lead = leader_ = true;  // the queue held only this write
    }
    if (!lead) {
      std::unique_lock<std::mutex> lock(write->mu);
      write->cv.wait(lock, [write] { return write->state != PendingWrite::State::kQueued; });
      if (write->state == PendingWrite::State::kDone) return write->outcome;
    }
    // This write leads: it is the oldest queued (a new leader found the
    // queue empty; a handed-over one is the front), so it is in its group.
    std::vector<W*> group;
    {
      std::lock_guard<std::mutex> lock(mu_);
      while (!queue_.empty() && group.size() < max_group) {
        group.push_back(queue_.front());
        queue_.pop_front();
      }
    }
    run_group(static_cast<const std::vector<W*>&>(group));
    W* next = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (queue_.empty()) {
        leader_ = false;
      } else {
        next = queue_.front();  // it takes itself and what queued behind it
      }
    }
    // The next group starts before this one's writers are woken.
    if (next != nullptr) Signal(*next, PendingWrite::State::kLead);
    for (W* w : group) {
      if (w != write) Signal(*w, PendingWrite::State::kDone);
    }
    return write->outcome;
  }

 private:
  // Sets w's state and wakes its thread (under w.mu, so that w, which lives
  // on that thread's stack, outlives the call).
  static void Signal(PendingWrite& w, PendingWrite::State state) {
    std::lock_guard<std::mutex> lock(w.mu);
    w.state = state;
    w.cv.notify_one();
  }

  std::mutex mu_;
  std::deque<W*> queue_;  // waiting writes, oldest first; guarded by mu_
  bool leader_ = false;   // a group is being run; guarded by mu_
};

}  // namespace handclasp::db::internal
