// Internal to db/: Store::SubscribeActivations for the PostgreSQL engine.
//
// Every Activate runs `SELECT pg_notify(kPgActivationChannel, cell_id)`
// inside its own transaction, so PostgreSQL sends the notification only
// when (and if) that transaction commits, to every connection LISTENing on
// the channel, whichever server made the change. The listener holds one
// dedicated connection (not from the pool) doing LISTEN, and a thread that
// waits on it and calls the callback with each notified cell id.
//
// Notifications sent while the listener was disconnected are lost: after
// every reconnect (with backoff, 100 ms doubling to 5 s) the callback is
// called once with an EMPTY cell id, meaning "something may have been
// missed, re-poll every cell" (the server treats "" as wake-all watchers).
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "db/postgres_pool.h"

namespace handclasp::db::internal {

inline constexpr const char* kPgActivationChannel = "handclasp_activations";

class PgActivationListener {
 public:
  PgActivationListener(PgConnectSettings settings,
                       std::function<void(const std::string& cell_id)> on_activation);
  ~PgActivationListener();  // stops and joins the thread
  PgActivationListener(const PgActivationListener&) = delete;
  PgActivationListener& operator=(const PgActivationListener&) = delete;

 private:
  void Run();
  // Sleeps up to `ms`; false when asked to stop meanwhile.
  bool SleepUnlessStopped(int ms);

  const PgConnectSettings settings_;
  const std::function<void(const std::string&)> on_activation_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;  // guarded by mu_
  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

}  // namespace handclasp::db::internal
