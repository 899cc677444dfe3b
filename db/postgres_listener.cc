#include "db/postgres_listener.h"

#include <algorithm>
#include <chrono>
#include <memory>

namespace handclasp::db::internal {
namespace {

constexpr int kFirstBackoffMs = 100;
constexpr int kMaxBackoffMs = 5000;
// How often the waiting thread looks at the stop flag.
constexpr long kWaitSliceUs = 100000;

class Receiver final : public pqxx::notification_receiver {
 public:
  Receiver(pqxx::connection& c, const std::function<void(const std::string&)>& on_activation)
      : pqxx::notification_receiver(c, kPgActivationChannel), on_activation_(on_activation) {}
  void operator()(const std::string& payload, int /*backend_pid*/) override {
    on_activation_(payload);
  }

 private:
  const std::function<void(const std::string&)>& on_activation_;
};

}  // namespace

PgActivationListener::PgActivationListener(
    PgConnectSettings settings, std::function<void(const std::string& cell_id)> on_activation)
    : settings_(std::move(settings)), on_activation_(std::move(on_activation)) {
  thread_ = std::thread([this] { Run(); });
}

PgActivationListener::~PgActivationListener() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  stopping_ = true;
  cv_.notify_all();
  thread_.join();
}

bool PgActivationListener::SleepUnlessStopped(int ms) {
  std::unique_lock<std::mutex> lock(mu_);
  return !cv_.wait_for(lock, std::chrono::milliseconds(ms), [this] { return stop_; });
}

void PgActivationListener::Run() {
  bool connected_before = false;
  int backoff_ms = kFirstBackoffMs;
  while (!stopping_) {
    PgConnectSettings settings = settings_;
    settings.statement_timeout_ms = 0;  // LISTEN waits as long as it likes
    settings.application_name = "handclaspd-listener";
    StatusOr<std::unique_ptr<pqxx::connection>> c = PgConnect(settings);
    if (!c.ok()) {
      if (!SleepUnlessStopped(backoff_ms)) return;
      backoff_ms = std::min(backoff_ms * 2, kMaxBackoffMs);
      continue;
    }
    try {
      Receiver receiver(**c, on_activation_);  // LISTEN handclasp_activations
      backoff_ms = kFirstBackoffMs;
      // While this thread was away notifications may have been lost.
      if (connected_before) on_activation_(std::string());
      connected_before = true;
      while (!stopping_) (*c)->await_notification(0, kWaitSliceUs);
    } catch (const std::exception&) {
      // The connection broke: reconnect (after a pause, so a server that is
      // down is not hammered).
      if (!SleepUnlessStopped(backoff_ms)) return;
      backoff_ms = std::min(backoff_ms * 2, kMaxBackoffMs);
    }
  }
}

}  // namespace handclasp::db::internal
