#include "db/sqlite_checkpointer.h"

#include <chrono>
#include <utility>

namespace handclasp::db::internal {

WalCheckpointer::WalCheckpointer(std::string path, int busy_timeout_ms, int threshold_pages,
                                 int idle_ms)
    : path_(std::move(path)),
      busy_timeout_ms_(busy_timeout_ms),
      threshold_pages_(threshold_pages),
      idle_ms_(idle_ms),
      thread_([this] { Run(); }) {}

WalCheckpointer::~WalCheckpointer() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void WalCheckpointer::Attach(sqlite3* writer) {
  (void)sqlite3_wal_hook(writer, &WalCheckpointer::OnCommit, this);
}

// Runs inside the writer's COMMIT, after the WAL was written and synced:
// cheap, and it must not use the writer's connection.
int WalCheckpointer::OnCommit(void* self, sqlite3* /*db*/, const char* /*schema*/, int wal_pages) {
  auto* checkpointer = static_cast<WalCheckpointer*>(self);
  bool wake = false;
  {
    std::lock_guard<std::mutex> lock(checkpointer->mu_);
    checkpointer->wal_pages_ = wal_pages;
    wake = checkpointer->threshold_pages_ > 0 && wal_pages >= checkpointer->threshold_pages_;
  }
  if (wake) checkpointer->cv_.notify_one();
  return SQLITE_OK;
}

void WalCheckpointer::Run() {
  std::unique_ptr<Connection> connection;  // opened on first use, kept
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    const bool due = cv_.wait_for(lock, std::chrono::milliseconds(idle_ms_), [this] {
      return stop_ || (threshold_pages_ > 0 && wal_pages_ >= threshold_pages_);
    });
    if (stop_) break;
    // Woken by the threshold, or idle with frames left to copy.
    if (threshold_pages_ <= 0 || (!due && wal_pages_ == 0)) continue;
    const int pages = wal_pages_;
    wal_pages_ = 0;
    lock.unlock();
    CheckpointOnce(&connection, pages >= kCatchUpFactor * threshold_pages_);
    lock.lock();
  }
}

void WalCheckpointer::CheckpointOnce(std::unique_ptr<Connection>* connection, bool catch_up) {
  if (*connection == nullptr || (*connection)->broken()) {
    ConnectionOptions options;
    options.busy_timeout_ms = busy_timeout_ms_;
    options.create_if_missing = false;
    StatusOr<std::unique_ptr<Connection>> opened = Connection::Open(path_, options);
    if (!opened.ok()) {
      ++failures_;  // the next commit past the threshold tries again
      return;
    }
    *connection = std::move(*opened);
  }
  int wal_frames = 0, copied_frames = 0;
  const int mode = catch_up ? SQLITE_CHECKPOINT_RESTART : SQLITE_CHECKPOINT_PASSIVE;
  const int rc =
      sqlite3_wal_checkpoint_v2((*connection)->raw(), nullptr, mode, &wal_frames, &copied_frames);
  if (rc == SQLITE_OK) {
    ++checkpoints_;
    if (catch_up) ++catch_ups_;
  } else {
    ++failures_;  // e.g. SQLITE_BUSY while another checkpoint runs: next time
  }
}

}  // namespace handclasp::db::internal
