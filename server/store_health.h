// Health follows the database: a thread pings the store (db::Store::Ping)
// every interval and reports NOT_SERVING through the gRPC health service
// while the database cannot be reached, SERVING again once it can, without a
// restart (a load balancer then sends the calls to another instance). Each
// change is logged once, not every ping.
#pragma once

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

#include "db/store.h"

namespace handclasp::server {

class StoreHealthMonitor {
 public:
  // `set_serving(bool)` is called on every change (and not before the
  // first one: the caller starts SERVING).
  StoreHealthMonitor(db::Store* store, std::function<void(bool)> set_serving,
                     std::chrono::milliseconds interval);
  // Stops the thread; no call of set_serving after it returns.
  ~StoreHealthMonitor();
  StoreHealthMonitor(const StoreHealthMonitor&) = delete;
  StoreHealthMonitor& operator=(const StoreHealthMonitor&) = delete;

 private:
  void Run();

  db::Store* store_;
  std::function<void(bool)> set_serving_;
  std::chrono::milliseconds interval_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;  // guarded by mutex_
  std::thread thread_;
};

}  // namespace handclasp::server
