#include "server/solve_pool.h"

#include <grpcpp/server_context.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <string>
#include <utility>

#include "server/status_map.h"

namespace handclasp::server {
namespace {

using Clock = std::chrono::steady_clock;

// How often a caller waiting for a queued job looks at its stop check, and
// how often the test delay polls it: well inside the 100 ms within which a
// stopped solve must answer.
constexpr std::chrono::milliseconds kPollInterval{5};

// The workers run under SCHED_IDLE. A solve is seconds of batch work;
// AddPoints and the reads are milliseconds that a cell PC or an operator
// waits for. Under SCHED_IDLE a waking RPC thread preempts a solve at once
// and is placed on a CPU that runs only solves as if it were idle, so the
// short calls keep their latency while every core solves (a lower nice value
// alone does not: measured, AddPoints' p99 still rose 2-3.5x on a busy
// host). The solves get all the CPU nothing else wants; on a host busy with
// other work they slow down instead of the calls (handclaspd
// --solve-priority normal turns this off). Best effort: when the policy
// cannot be set, nice 19.
void LowerThisThreadsPriority() {
  sched_param param{};
  param.sched_priority = 0;
  if (sched_setscheduler(0, SCHED_IDLE, &param) == 0) return;  // 0: this thread (Linux)
  const auto tid = static_cast<id_t>(syscall(SYS_gettid));
  (void)setpriority(PRIO_PROCESS, tid, 19);
}

Status ShuttingDown() {
  return Status(StatusCode::kCancelled,
                "the server is shutting down and stopped the solve; nothing was stored; solve "
                "again when the server is back");
}

Status NeverStarted(const Status& stop) {
  return Status(stop.code(), stop.message() +
                                 " (the solve was still waiting for a free solver and never "
                                 "started)");
}

// The test-only failpoint: a slow solve that polls its stop check.
Status TestDelay(const StopCheck& stop, std::chrono::milliseconds delay) {
  const auto end = Clock::now() + delay;
  while (true) {
    if (Status s = stop(); !s.ok()) return s;
    const auto now = Clock::now();
    if (now >= end) return OkStatus();
    std::this_thread::sleep_for(std::min<Clock::duration>(kPollInterval, end - now));
  }
}

}  // namespace

struct SolvePool::Task {
  enum class State { kQueued, kRunning, kDone };
  const Job* job = nullptr;
  StopCheck stop;  // the caller's, folded with cancelled_
  State state = State::kQueued;
  Status result;
  std::condition_variable done_cv;  // with SolvePool::mutex_
};

SolvePoolOptions ResolveSolvePoolOptions(SolvePoolOptions options) {
  if (options.threads <= 0) {
    options.threads = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  }
  if (options.max_queued < 0) options.max_queued = 2 * options.threads;
  return options;
}

SolvePool::SolvePool(SolvePoolOptions options) : options_(ResolveSolvePoolOptions(options)) {
  workers_.reserve(options_.threads);
  for (int i = 0; i < options_.threads; ++i) workers_.emplace_back([this] { Work(); });
}

SolvePool::~SolvePool() {
  CancelAll();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    for (const auto& task : queue_) {
      task->result = ShuttingDown();
      task->state = Task::State::kDone;
      task->done_cv.notify_all();
    }
    queue_.clear();
  }
  work_cv_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void SolvePool::CancelAll() { cancelled_.store(true); }

Status SolvePool::Busy(std::chrono::milliseconds* retry_after) const {
  // A queue slot frees when a running solve ends: about one mean solve time,
  // at least a second (so that refused clients do not spin) and at most 30 s.
  const auto hint =
      std::chrono::milliseconds(static_cast<int64_t>(std::clamp(mean_solve_ms_, 1000.0, 30000.0)));
  if (retry_after != nullptr) *retry_after = hint;
  const int admitted = running_ + static_cast<int>(queue_.size());
  const long retry_s = std::lround(std::ceil(static_cast<double>(hint.count()) / 1000.0));
  return Status(StatusCode::kResourceExhausted,
                "the server is busy solving " + std::to_string(admitted) +
                    (admitted == 1 ? " session (" : " sessions (") + std::to_string(running_) +
                    " running, " + std::to_string(queue_.size()) + " waiting; it solves " +
                    std::to_string(options_.threads) + " at once and lets at most " +
                    std::to_string(options_.max_queued) +
                    " wait); nothing was done; retry in about " + std::to_string(retry_s) + " s");
}

Status SolvePool::CheckRoom(std::chrono::milliseconds* retry_after) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (static_cast<int>(queue_.size()) + running_ >= options_.threads + options_.max_queued) {
    return Busy(retry_after);
  }
  return OkStatus();
}

Status SolvePool::Run(const StopCheck& stop, const Job& job,
                      std::chrono::milliseconds* retry_after) {
  auto task = std::make_shared<Task>();
  task->job = &job;
  task->stop = [this, &stop]() -> Status {
    if (cancelled_.load()) return ShuttingDown();
    return stop ? stop() : OkStatus();
  };
  if (Status s = task->stop(); !s.ok()) return cancelled_.load() ? s : NeverStarted(s);
  std::unique_lock<std::mutex> lock(mutex_);
  if (static_cast<int>(queue_.size()) + running_ >= options_.threads + options_.max_queued) {
    return Busy(retry_after);
  }
  queue_.push_back(task);
  work_cv_.notify_one();
  while (task->state == Task::State::kQueued) {
    task->done_cv.wait_for(lock, kPollInterval);
    if (task->state != Task::State::kQueued) break;
    // Still waiting for a worker: past its deadline, cancelled or at
    // shutdown it is withdrawn, so that it never starts.
    if (Status s = task->stop(); !s.ok()) {
      queue_.erase(std::find(queue_.begin(), queue_.end(), task));
      return cancelled_.load() ? s : NeverStarted(s);
    }
  }
  // Running: the job polls the stop check itself.
  task->done_cv.wait(lock, [&] { return task->state == Task::State::kDone; });
  return task->result;
}

void SolvePool::Work() {
  if (options_.idle_priority) LowerThisThreadsPriority();
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    work_cv_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
    if (queue_.empty()) return;  // stopping
    std::shared_ptr<Task> task = queue_.front();
    queue_.pop_front();
    task->state = Task::State::kRunning;
    ++running_;
    lock.unlock();

    const auto start = Clock::now();
    Status result = task->stop();
    const bool started = result.ok();
    if (!started) {
      if (!cancelled_.load()) result = NeverStarted(result);
    } else {
      try {
        if (options_.test_solve_delay.count() > 0) {
          result = TestDelay(task->stop, options_.test_solve_delay);
        }
        if (result.ok()) result = (*task->job)(task->stop);
      } catch (const std::exception& e) {
        result = InternalError(std::string("internal error in the solve: ") + e.what());
      } catch (...) {
        result = InternalError("internal error in the solve");
      }
    }
    const double elapsed_ms =
        std::chrono::duration<double, std::milli>(Clock::now() - start).count();

    lock.lock();
    --running_;
    if (started) mean_solve_ms_ = 0.8 * mean_solve_ms_ + 0.2 * elapsed_ms;
    task->result = std::move(result);
    task->state = Task::State::kDone;
    task->done_cv.notify_all();
  }
}

grpc::Status PoolAnswer(grpc::ServerContext* context, const Status& status,
                        std::chrono::milliseconds retry_after) {
  if (status.code() == StatusCode::kResourceExhausted && retry_after.count() > 0) {
    context->AddTrailingMetadata("grpc-retry-pushback-ms", std::to_string(retry_after.count()));
  }
  return ToGrpcStatus(status);
}

grpc::Status RefuseIfFull(const SolvePool& pool, grpc::ServerContext* context) {
  std::chrono::milliseconds retry_after{0};
  if (Status s = pool.CheckRoom(&retry_after); !s.ok()) {
    return PoolAnswer(context, s, retry_after);
  }
  return grpc::Status::OK;
}

StopCheck CallStopCheck(const grpc::ServerContext& context) {
  const std::chrono::system_clock::time_point deadline = context.deadline();
  return [&context, deadline]() -> Status {
    const auto now = std::chrono::system_clock::now();
    // The client's copy of the deadline runs out a little before the
    // server's (which counts from the request's arrival), and its timer then
    // cancels the call: a cancellation this close to the deadline is the
    // deadline.
    constexpr auto kClientDeadlineLead = std::chrono::milliseconds(100);
    const bool cancelled = context.IsCancelled();
    if (now >= deadline || (cancelled && deadline - now <= kClientDeadlineLead)) {
      return Status(StatusCode::kDeadlineExceeded,
                    "the call's deadline passed before the solve finished: it was stopped and "
                    "nothing was stored; give SolveSession a longer deadline (handclasp "
                    "--timeout SECONDS) or solve fewer points");
    }
    if (cancelled) {
      return Status(StatusCode::kCancelled,
                    "the call was cancelled before the solve finished: it was stopped and "
                    "nothing was stored");
    }
    return OkStatus();
  };
}

}  // namespace handclasp::server
