// Internal to db/: RAII over a SQLite connection, its cached prepared
// statements and its transactions, with every SQLite return code checked and
// mapped to a Status. Not part of the Store interface; tests use it to
// reach the raw file.
//
// A Connection is used by one thread at a time (the store hands connections
// out exclusively), so statements are never shared across threads.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

#include "core/status.h"

namespace handclasp::db::internal {

// Maps an SQLite result code (primary or extended) to an Error carrying
// `context` and sqlite3_errmsg(db) (or sqlite3_errstr(rc) when db is null).
Status SqliteError(sqlite3* db, int rc, std::string_view context);

// A text value bound as NULL when empty.
struct TextOrNull {
  std::string_view text;
};

class Connection;

// A cached prepared statement. Use through StatementRef.
class Statement {
 public:
  Statement(Connection* connection, sqlite3_stmt* stmt, const char* sql)
      : connection_(connection), stmt_(stmt), sql_(sql) {}
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // Binds parameters 1..n in order.
  template <typename... Args>
  Status BindAll(const Args&... args) {
    int index = 0;
    Status status;
    ((status.ok() ? (status = BindOne(++index, args), 0) : 0), ...);
    return status;
  }
  Status BindOne(int index, int64_t value);
  Status BindOne(int index, int value) { return BindOne(index, static_cast<int64_t>(value)); }
  Status BindOne(int index, double value);
  Status BindOne(int index, std::string_view value);
  Status BindOne(int index, const std::string& value) {
    return BindOne(index, std::string_view(value));
  }
  Status BindOne(int index, const char* value) { return BindOne(index, std::string_view(value)); }
  Status BindOne(int index, TextOrNull value);
  Status BindOne(int index, std::nullopt_t);
  Status BindOne(int index, const std::optional<int64_t>& value);

  // true: a row is available; false: done.
  StatusOr<bool> Step();
  // Steps to completion, ignoring rows.
  Status Run();

  bool IsNull(int column) const;
  int64_t Int64(int column) const;
  double Double(int column) const;
  std::optional<int64_t> OptionalInt64(int column) const;
  // NULL reads as "". A NULL pointer for a non-NULL value (out of memory)
  // is remembered and reported by the next Step() or CheckColumns().
  std::string Text(int column);
  Status CheckColumns();

  // Resets and clears bindings so the statement can be reused.
  void Reset();

 private:
  Connection* connection_;
  sqlite3_stmt* stmt_;
  const char* sql_;
  bool column_error_ = false;
};

// Scoped use of a cached statement: resets it on destruction.
class StatementRef {
 public:
  explicit StatementRef(Statement* statement) : statement_(statement) {}
  StatementRef(StatementRef&& other) noexcept : statement_(other.statement_) {
    other.statement_ = nullptr;
  }
  StatementRef& operator=(StatementRef&&) = delete;
  ~StatementRef() {
    if (statement_ != nullptr) statement_->Reset();
  }
  Statement* operator->() const { return statement_; }
  Statement& operator*() const { return *statement_; }

 private:
  Statement* statement_;
};

struct ConnectionOptions {
  int busy_timeout_ms = 5000;
  bool create_if_missing = true;
  // A reader runs with PRAGMA query_only=ON and does not set journal_mode.
  bool reader = false;
  // Open through the WAL write-gathering VFS (sqlite_wal_buffer.h): a
  // transaction's WAL frames reach the file in one write at its sync. Safe
  // because every connection runs with synchronous=FULL (checked at open).
  bool gather_wal_writes = false;
};

class Connection {
 public:
  // Opens the file and applies the per-connection settings: extended result
  // codes, busy timeout, foreign_keys=ON, synchronous=FULL, and (writer)
  // journal_mode=WAL, each checked by reading the setting back.
  static StatusOr<std::unique_ptr<Connection>> Open(const std::string& path,
                                                    const ConnectionOptions& options);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  sqlite3* raw() const { return db_; }

  // A cached prepared statement for `sql` (which must outlive the
  // connection: pass string literals). Not re-entrant per SQL text.
  StatusOr<StatementRef> Prepare(const char* sql);
  // Runs a script of one or more statements without caching.
  Status Exec(const char* sql, std::string_view context);
  // Reads a single-integer PRAGMA (or any one-value query).
  StatusOr<int64_t> QueryInt(const char* sql);

  // A connection whose transaction state is unknown (a failed ROLLBACK) is
  // broken and must be discarded.
  bool broken() const { return broken_; }
  void MarkBroken() { broken_ = true; }

 private:
  explicit Connection(sqlite3* db) : db_(db) {}
  Status Configure(const ConnectionOptions& options);

  sqlite3* db_;
  bool broken_ = false;
  std::unordered_map<const char*, std::unique_ptr<Statement>> cache_;
};

// BEGIN (read: deferred, a consistent snapshot) or BEGIN IMMEDIATE (write:
// takes the write lock up front, so it never fails with SQLITE_BUSY later).
// Rolls back in the destructor unless committed; never throws.
class Transaction {
 public:
  enum class Mode { kRead, kWrite };
  static StatusOr<Transaction> Begin(Connection& connection, Mode mode);
  Transaction(Transaction&& other) noexcept : connection_(other.connection_) {
    other.connection_ = nullptr;
  }
  Transaction& operator=(Transaction&&) = delete;
  ~Transaction();

  Status Commit();

 private:
  explicit Transaction(Connection* connection) : connection_(connection) {}
  Connection* connection_;  // null once committed or rolled back
};

}  // namespace handclasp::db::internal
