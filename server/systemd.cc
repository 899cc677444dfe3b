#include "server/systemd.h"

#include <systemd/sd-daemon.h>

#include <cstdint>

namespace handclasp::server {

void NotifyReady(const std::string& status) { sd_notify(0, ("READY=1\nSTATUS=" + status).c_str()); }

void NotifyReloading() { sd_notify(0, "RELOADING=1"); }

void NotifyStopping(const std::string& status) {
  sd_notify(0, ("STOPPING=1\nSTATUS=" + status).c_str());
}

Watchdog::Watchdog() {
  uint64_t timeout_us = 0;
  // 0 (unset_environment): the variables stay for a later look (tests, logs).
  if (sd_watchdog_enabled(0, &timeout_us) <= 0 || timeout_us == 0) return;
  interval_us_ = std::chrono::microseconds(static_cast<int64_t>(timeout_us / 2));
  sd_notify(0, "WATCHDOG=1");
  thread_ = std::thread([this] { Loop(); });
}

Watchdog::~Watchdog() {
  if (!thread_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

void Watchdog::Loop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!wake_.wait_for(lock, interval_us_, [this] { return stop_; })) {
    sd_notify(0, "WATCHDOG=1");
  }
}

}  // namespace handclasp::server
