// The bounded pool SolveSession's solves run on (issue 12, "Bounds in the
// server"). A solve can take seconds of CPU; run on the RPC threads, a burst
// of them would take every thread of the gRPC server (--max-threads) and
// every core, and AddPoints and the reads would wait behind them. Here at
// most `threads` solves run at once and at most `max_queued` more wait for a
// worker; beyond that a solve is refused at once (RESOURCE_EXHAUSTED, with a
// retry hint), so the RPC threads blocked on solves are bounded by
// threads + max_queued, whatever the clients do.
//
// Every job gets a stop check (core/estimator.h, StopCheck): the caller's
// (deadline, cancellation; CallStopCheck below) folded with the pool's own
// cancellation at shutdown (CancelAll). The core polls it; a job still
// queued when its check turns non-OK is withdrawn and never starts.
//
//   SolvePool pool(SolvePoolOptions{});  // as many threads as cores
//   StatusOr<Solution> solution = ...;
//   Status s = pool.Run(CallStopCheck(*context), [&](const StopCheck& stop) {
//     ... problem.stop = stop; solution = Solve(problem, kind); return stop();
//   });
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "core/estimator.h"
#include "core/status.h"

namespace grpc {
class ServerContext;
class Status;
}  // namespace grpc

namespace handclasp::server {

struct SolvePoolOptions {
  // Solves run at once; 0 = the number of cores (std::thread::hardware_concurrency).
  int threads = 0;
  // Solves that may wait for a free worker; -1 = twice the threads.
  int max_queued = -1;
  // Workers under SCHED_IDLE (solve_pool.cc says why); false: the normal
  // policy, for a host shared with other CPU-heavy work, where idle solves
  // could starve.
  bool idle_priority = true;
  // TEST ONLY (HANDCLASP_FAILPOINT_SOLVE_DELAY_MS, read by handclaspd at
  // start): every job first spends this long polling its stop check every
  // few ms, as a slow solve in a core that polls would, so that the e2e tests
  // exercise deadlines, cancellation and shutdown independently of how fast
  // the core is. Zero in production.
  std::chrono::milliseconds test_solve_delay{0};
};

// `options` with the defaults resolved (threads >= 1, max_queued >= 0).
SolvePoolOptions ResolveSolvePoolOptions(SolvePoolOptions options);

class SolvePool {
 public:
  using Job = std::function<Status(const StopCheck& stop)>;

  explicit SolvePool(SolvePoolOptions options);
  // Cancels what is left (CancelAll) and joins the workers.
  ~SolvePool();
  SolvePool(const SolvePool&) = delete;
  SolvePool& operator=(const SolvePool&) = delete;

  // Runs `job` on a worker and blocks until it has returned; `job` gets
  // `stop` folded with the pool's cancellation. Returns
  //  - RESOURCE_EXHAUSTED at once when threads + max_queued solves are
  //    already admitted (the message says how busy and when to retry;
  //    `*retry_after` gets the hint),
  //  - the stop status (DEADLINE_EXCEEDED, CANCELLED) when it turns non-OK
  //    while the job waits for a worker: the job never starts,
  //  - CANCELLED after CancelAll,
  //  - otherwise what `job` returned (INTERNAL if it threw).
  // `stop` and `job` are used only until Run returns.
  Status Run(const StopCheck& stop, const Job& job,
             std::chrono::milliseconds* retry_after = nullptr);

  // RESOURCE_EXHAUSTED (as Run would answer) when a job submitted now would
  // be refused, else OK: lets a handler refuse before it reads a large
  // session for nothing. Only a hint, since others may submit meanwhile; Run
  // decides.
  Status CheckRoom(std::chrono::milliseconds* retry_after = nullptr) const;

  // Shutdown: running jobs' stop checks turn CANCELLED, queued jobs are
  // withdrawn, new ones are refused. Idempotent.
  void CancelAll();

  int threads() const { return options_.threads; }
  int max_queued() const { return options_.max_queued; }

 private:
  struct Task;
  void Work();
  Status Busy(std::chrono::milliseconds* retry_after) const;  // holds mutex_

  const SolvePoolOptions options_;
  std::atomic<bool> cancelled_{false};
  mutable std::mutex mutex_;
  std::condition_variable work_cv_;
  std::deque<std::shared_ptr<Task>> queue_;  // guarded by mutex_
  int running_ = 0;                          // guarded by mutex_
  bool stopping_ = false;                    // guarded by mutex_
  double mean_solve_ms_ = 1000.0;            // guarded by mutex_; for the retry hint
  std::vector<std::thread> workers_;
};

// SolveSession's answer for a solve the pool refused or stopped: `status`
// as a grpc::Status (status_map.h), and for a full pool the retry hint in
// the trailing metadata "grpc-retry-pushback-ms" (the key gRPC's retry
// policies honour).
grpc::Status PoolAnswer(grpc::ServerContext* context, const Status& status,
                        std::chrono::milliseconds retry_after);

// OK when the pool has room for one more solve, else PoolAnswer of the
// refusal (CheckRoom).
grpc::Status RefuseIfFull(const SolvePool& pool, grpc::ServerContext* context);

// The stop check of a call: DEADLINE_EXCEEDED once context.deadline() has
// passed, CANCELLED once the call is cancelled (context.IsCancelled(), which
// gRPC documents as thread-safe for the sync API, so a worker may poll it).
// `context` must outlive the check (SolveSession waits for its solve).
StopCheck CallStopCheck(const grpc::ServerContext& context);

}  // namespace handclasp::server
