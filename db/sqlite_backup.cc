// handclasp::db::BackupSqlite (db/backup.h): SQLite's online backup API over
// one read snapshot of the source.
#include <fcntl.h>
#include <sqlite3.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "db/backup.h"
#include "db/migrations.h"
#include "db/sqlite_connection.h"

namespace handclasp::db {
namespace {

using internal::Connection;
using internal::ConnectionOptions;
using internal::SqliteError;
using internal::Transaction;

struct SqliteCloser {
  void operator()(sqlite3* db) const { sqlite3_close_v2(db); }
};

// fsync of the folder, so that the rename itself survives a power cut.
void SyncFolder(const std::filesystem::path& file) {
  const std::string dir = file.parent_path().empty() ? "." : file.parent_path().string();
  const int fd = open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd >= 0) {
    fsync(fd);
    close(fd);
  }
}

}  // namespace

StatusOr<BackupResult> BackupSqlite(const std::string& from, const std::string& to,
                                    const BackupOptions& options) {
  std::error_code ec;
  if (!std::filesystem::exists(from, ec)) {
    return NotFoundError("--db " + from + ": no such file");
  }
  if (std::filesystem::exists(to, ec)) {
    return AlreadyExistsError("--to " + to +
                              ": the file exists; a backup never overwrites one, pick a new name");
  }
  if (options.pages_per_step < 1 || options.step_sleep_ms < 0) {
    return InvalidArgumentError("pages_per_step must be at least 1, step_sleep_ms at least 0");
  }

  ConnectionOptions source_options;
  source_options.reader = true;
  source_options.create_if_missing = false;
  StatusOr<std::unique_ptr<Connection>> source = Connection::Open(from, source_options);
  if (!source.ok()) return source.status().Annotated("--db " + from);
  StatusOr<int64_t> app_id = (*source)->QueryInt("PRAGMA application_id");
  if (!app_id.ok()) return app_id.status().Annotated("--db " + from);
  if (*app_id != internal::kApplicationId) {
    return FailedPreconditionError("--db " + from + " is not a handclasp store (application_id " +
                                   std::to_string(*app_id) + ")");
  }
  // One snapshot for the whole copy: with a read transaction open on the
  // source, every step reads the same snapshot, and writes committed by the
  // server meanwhile neither show up in the copy nor restart it.
  StatusOr<Transaction> snapshot = Transaction::Begin(**source, Transaction::Mode::kRead);
  if (!snapshot.ok()) return snapshot.status().Annotated("--db " + from);
  StatusOr<int64_t> schema = (*source)->QueryInt("SELECT count(*) FROM sqlite_master");
  if (!schema.ok()) return schema.status().Annotated("--db " + from);

  const std::string partial = to + ".partial";
  std::filesystem::remove(partial, ec);  // a leftover of an interrupted backup
  sqlite3* raw_dest = nullptr;
  int rc =
      sqlite3_open_v2(partial.c_str(), &raw_dest,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  std::unique_ptr<sqlite3, SqliteCloser> dest(raw_dest);
  if (rc != SQLITE_OK) return SqliteError(dest.get(), rc, "--to " + partial);
  sqlite3_extended_result_codes(dest.get(), 1);
  rc = sqlite3_exec(dest.get(), "PRAGMA synchronous=FULL", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) return SqliteError(dest.get(), rc, "--to " + partial);

  BackupResult result;
  sqlite3_backup* backup = sqlite3_backup_init(dest.get(), "main", (*source)->raw(), "main");
  if (backup == nullptr) {
    const Status s = SqliteError(dest.get(), sqlite3_errcode(dest.get()), "backup of " + from);
    dest.reset();
    std::filesystem::remove(partial, ec);
    return s;
  }
  while (true) {
    rc = sqlite3_backup_step(backup, options.pages_per_step);
    ++result.steps;
    if (options.progress) {
      options.progress(sqlite3_backup_remaining(backup), sqlite3_backup_pagecount(backup));
    }
    if (rc == SQLITE_DONE) break;
    if (rc == SQLITE_OK) {
      if (options.step_sleep_ms > 0) sqlite3_sleep(options.step_sleep_ms);
      continue;
    }
    if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED) {
      sqlite3_sleep(10);  // the destination is locked by someone else: wait
      continue;
    }
    break;
  }
  result.pages = sqlite3_backup_pagecount(backup);
  sqlite3_backup_finish(backup);
  if (rc != SQLITE_DONE) {
    const Status s = SqliteError(dest.get(), rc, "backup of " + from + " into " + partial);
    dest.reset();
    std::filesystem::remove(partial, ec);
    return s;
  }
  rc = sqlite3_errcode(dest.get());
  dest.reset();  // closes: the copy is committed (synchronous=FULL) and closed
  (void)snapshot->Commit();
  if (rc != SQLITE_OK && rc != SQLITE_DONE) {
    std::filesystem::remove(partial, ec);
    return SqliteError(nullptr, rc, "backup into " + partial);
  }
  std::filesystem::rename(partial, to, ec);
  if (ec) {
    return UnavailableError("backup: cannot rename " + partial + " to " + to + ": " + ec.message());
  }
  SyncFolder(to);
  result.bytes = static_cast<int64_t>(std::filesystem::file_size(to, ec));
  return result;
}

}  // namespace handclasp::db
