// How the core stops a solve that is no longer wanted: the caller's
// StopCheck (Problem::stop), polled between the steps of a solve and every
// so many items of work inside the long ones.
//
// Why counting and not a clock: the core reads no clock (core/README.md,
// "Layering"); the caller's check may (a deadline), and polling it costs a
// function call, so the core polls every kItemsPerPoll items (one item is
// about one point's residual, a few nanoseconds), i.e. every 0.1-1 ms of work
// on this machine, and at every step boundary. A solve of 100,000 points then
// stops within a few milliseconds of the check turning non-OK.
#pragma once

#include <cstdint>
#include <functional>
#include <utility>

#include "core/status.h"

namespace handclasp {

// Lets the caller stop a solve (see Problem::stop): OK to go on, or the status
// to stop with (CANCELLED or DEADLINE_EXCEEDED), which the solve returns
// unchanged instead of a solution. Empty: never stops.
using StopCheck = std::function<Status()>;

class StopPoller {
 public:
  // Items of work between two polls in Tick().
  static constexpr std::int64_t kItemsPerPoll = std::int64_t{1} << 15;

  StopPoller() = default;
  explicit StopPoller(StopCheck check) : check_(std::move(check)) {}

  // Polls the check now. Once it answered non-OK, that answer stays: a solve
  // that was told to stop never resumes, and every later poll returns it.
  Status Poll() {
    since_poll_ = 0;
    if (status_.ok() && check_) {
      ++polls_;
      status_ = check_();
    }
    return status_;
  }

  // Counts `items` of work and polls once kItemsPerPoll have accumulated.
  Status Tick(std::int64_t items = 1) {
    since_poll_ += items;
    if (since_poll_ < kItemsPerPoll) return status_;
    return Poll();
  }

  bool stopped() const { return !status_.ok(); }
  const Status& status() const { return status_; }
  // How often the check was called (tests and benchmarks).
  std::int64_t polls() const { return polls_; }

 private:
  StopCheck check_;
  Status status_ = Status::Ok();
  std::int64_t since_poll_ = 0;
  std::int64_t polls_ = 0;
};

}  // namespace handclasp
