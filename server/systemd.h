// handclaspd and its service manager: the sd_notify(3) protocol of a
// Type=notify systemd unit (libsystemd), and the watchdog.
//
// Outside systemd ($NOTIFY_SOCKET unset) every call does nothing, so the
// program behaves the same when started by hand, by tests or in a container
// without systemd.
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>

namespace handclasp::server {

// READY=1: the gRPC server serves (called after it is bound and health says
// SERVING, never before), with a STATUS= line for `systemctl status`.
void NotifyReady(const std::string& status);
// RELOADING=1 while a SIGHUP is applied; NotifyReady again afterwards.
void NotifyReloading();
// STOPPING=1: shutdown has begun (before the grace period).
void NotifyStopping(const std::string& status);

// Sends WATCHDOG=1 from its own thread every half of the interval that the
// service manager asked for (WatchdogSec= in the unit, passed as
// $WATCHDOG_USEC; sd_watchdog_enabled(3)), until destroyed. Without a
// watchdog it starts no thread. The pings say that the process is alive and
// scheduled; a call stuck in the store does not stop them (the store has its
// own busy timeout for that).
class Watchdog {
 public:
  Watchdog();
  ~Watchdog();
  Watchdog(const Watchdog&) = delete;
  Watchdog& operator=(const Watchdog&) = delete;

  bool enabled() const { return interval_us_.count() > 0; }
  // The ping interval (half the manager's timeout); 0 when disabled.
  std::chrono::microseconds interval() const { return interval_us_; }

 private:
  void Loop();

  std::chrono::microseconds interval_us_{0};
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;  // guarded by mutex_
  std::thread thread_;
};

}  // namespace handclasp::server
