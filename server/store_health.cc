#include "server/store_health.h"

#include <spdlog/spdlog.h>

#include <utility>

namespace handclasp::server {

StoreHealthMonitor::StoreHealthMonitor(db::Store* store, std::function<void(bool)> set_serving,
                                       std::chrono::milliseconds interval)
    : store_(store), set_serving_(std::move(set_serving)), interval_(interval) {
  thread_ = std::thread([this] { Run(); });
}

StoreHealthMonitor::~StoreHealthMonitor() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void StoreHealthMonitor::Run() {
  bool serving = true;
  std::unique_lock<std::mutex> lock(mutex_);
  while (!cv_.wait_for(lock, interval_, [this] { return stop_; })) {
    lock.unlock();
    const Status ping = store_->Ping();
    lock.lock();
    if (stop_) return;
    if (ping.ok() == serving) continue;
    serving = ping.ok();
    if (serving) {
      spdlog::info("the database is reachable again: health SERVING");
    } else {
      spdlog::error("the database cannot be reached: health NOT_SERVING ({})", ping.ToString());
    }
    set_serving_(serving);
  }
}

}  // namespace handclasp::server
