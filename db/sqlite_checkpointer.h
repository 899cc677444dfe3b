// WAL checkpoints on a thread of their own, off the request path.
//
// SQLite's default checkpoints the WAL inside the COMMIT that takes it past
// 1000 pages: that commit's callers (a whole group of writes, sqlite_store.h)
// then wait while every page is copied into the database file and the file
// is fsynced. Here the writer connection's WAL hook, which replaces the
// automatic checkpoint, only notes the WAL's size and wakes this thread once
// it passes the threshold; the thread runs a PASSIVE checkpoint on its own
// connection, which copies what no reader still needs and never blocks a
// reader or the writer. Once every frame is copied, the next write starts the
// WAL from its beginning again, so the file stays near the threshold's size.
// Under writes without a pause a PASSIVE checkpoint never catches up (new
// frames arrive while it copies) and the WAL would grow without bound; once
// it holds kCatchUpFactor times the threshold, the thread runs a RESTART
// checkpoint instead, which waits (up to the busy timeout) for the writer's
// current transaction, holds the next writes back while it copies, and lets
// the WAL start over: back-pressure only when the disk cannot keep up.
// Durability is unchanged: a COMMIT is durable once the WAL is fsynced
// (synchronous=FULL); the checkpoint fsyncs the WAL before and the database
// file after copying.
#pragma once

#include <sqlite3.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "db/sqlite_connection.h"

namespace handclasp::db::internal {

class WalCheckpointer {
 public:
  // Checkpoints `path` once its WAL holds `threshold_pages` pages (and, when
  // anything is left, every `idle_ms` ms); threshold_pages 0: never (the WAL
  // grows until the store is closed; for tests).
  WalCheckpointer(std::string path, int busy_timeout_ms, int threshold_pages, int idle_ms = 2000);
  ~WalCheckpointer();  // stops the thread; a checkpoint under way finishes first
  WalCheckpointer(const WalCheckpointer&) = delete;
  WalCheckpointer& operator=(const WalCheckpointer&) = delete;

  // Installs the WAL hook on the writer connection (again after the writer
  // was reopened); this also switches SQLite's automatic checkpoint off.
  void Attach(sqlite3* writer);

  static constexpr int kCatchUpFactor = 4;

  int64_t checkpoints() const { return checkpoints_.load(); }
  int64_t catch_ups() const { return catch_ups_.load(); }  // RESTART checkpoints
  int64_t failures() const { return failures_.load(); }

 private:
  static int OnCommit(void* self, sqlite3* db, const char* schema, int wal_pages);
  void Run();
  void CheckpointOnce(std::unique_ptr<Connection>* connection, bool catch_up);

  const std::string path_;
  const int busy_timeout_ms_;
  const int threshold_pages_;
  const int idle_ms_;
  std::mutex mu_;
  std::condition_variable cv_;
  int wal_pages_ = 0;  // after the latest commit; guarded by mu_
  bool stop_ = false;  // guarded by mu_
  std::atomic<int64_t> checkpoints_{0};
  std::atomic<int64_t> failures_{0};
  std::atomic<int64_t> catch_ups_{0};
  std::thread thread_;  // last: starts once the members above exist
};

}  // namespace handclasp::db::internal
