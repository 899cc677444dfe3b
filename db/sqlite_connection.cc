#include "db/sqlite_connection.h"

#include <fcntl.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <utility>

#include "core/error_reason.h"
#include "db/sqlite_wal_buffer.h"
namespace handclasp::db::internal {
namespace {

// The database file of `db`, or "" (no handle, or a temporary database).
std::string FileOf(sqlite3* db) {
  if (db == nullptr) return {};
  const char* file = sqlite3_db_filename(db, "main");
  return file != nullptr ? file : "";
}

// The first of the file, its -wal and its folder that this process may not
// write now, with the reason; "" when there is none. SQLite does not keep
// the errno of a failed commit (sqlite3_system_errno() is 0 then), so an
// I/O error is explained by looking at the files afterwards.
std::string NotWritable(const std::string& file) {
  if (file.empty()) return {};
  const size_t slash = file.rfind('/');
  const std::string folder = slash == std::string::npos ? "." : file.substr(0, slash + 1);
  for (const std::string& path : {file, file + "-wal", folder}) {
    if (faccessat(AT_FDCWD, path.c_str(), W_OK, AT_EACCESS) != 0 && errno != ENOENT) {
      return path + ": " + std::strerror(errno);
    }
  }
  return {};
}

bool VolumeFull(const std::string& file) {
  struct statvfs volume;
  if (file.empty() || statvfs(file.c_str(), &volume) != 0) return false;
  return (geteuid() == 0 ? volume.f_bfree : volume.f_bavail) == 0;
}

// What the operator has to do, naming the file: nothing else in the message
// says which volume.
std::string DiskFullHint(const std::string& file) {
  return " (disk full: no space is left on the volume holding " +
         (file.empty() ? std::string("the database") : file) + "; free space there, then retry)";
}

std::string ReadOnlyHint(const std::string& file, const std::string& why) {
  return " (the database " + (file.empty() ? std::string("file") : file) +
         " is read-only for this process" + (why.empty() ? "" : ": " + why) +
         "; make the file, its -wal and its folder writable for the server's user: check the "
         "mount, the permissions and chattr)";
}

}  // namespace

Status SqliteError(sqlite3* db, int rc, std::string_view context) {
  const char* detail = nullptr;
  if (db != nullptr) detail = sqlite3_errmsg(db);
  if (detail == nullptr || *detail == '\0') detail = sqlite3_errstr(rc);
  std::string message(context);
  message += ": ";
  message += detail;

  // An I/O error may be a full volume (ENOSPC from an fsync or a shm
  // extension) or a file that turned read-only under open descriptors
  // (EROFS after an emergency remount, EPERM for chattr +i), which the
  // operator fixes differently from a failing disk.
  const std::string file = FileOf(db);
  const int sys_errno = db != nullptr ? sqlite3_system_errno(db) : 0;
  if ((rc & 0xff) == SQLITE_IOERR) {
    if (sys_errno == ENOSPC || sys_errno == EDQUOT || VolumeFull(file)) {
      message += DiskFullHint(file);
      return ResourceExhaustedError(std::move(message))
          .set_engine_code(rc)
          .set_reason(reason::kDiskFull);
    }
    if (const std::string why = NotWritable(file); !why.empty()) {
      message += ReadOnlyHint(file, why);
      return UnavailableError(std::move(message)).set_engine_code(rc);
    }
  }

  StatusCode code = StatusCode::kInternal;
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      code = StatusCode::kUnavailable;
      message += " (the database is locked by another writer; retry)";
      break;
    case SQLITE_CONSTRAINT:
      switch (rc) {
        case SQLITE_CONSTRAINT_PRIMARYKEY:
        case SQLITE_CONSTRAINT_UNIQUE:
          code = StatusCode::kAlreadyExists;
          break;
        case SQLITE_CONSTRAINT_CHECK:
        case SQLITE_CONSTRAINT_NOTNULL:
        case SQLITE_CONSTRAINT_DATATYPE:
          code = StatusCode::kInvalidArgument;
          break;
        default:  // FOREIGNKEY, TRIGGER (immutability guards), ...
          code = StatusCode::kFailedPrecondition;
          break;
      }
      break;
    case SQLITE_FULL:
      code = StatusCode::kResourceExhausted;
      message += DiskFullHint(file);
      break;
    case SQLITE_NOMEM:
      code = StatusCode::kResourceExhausted;
      break;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      code = StatusCode::kDataLoss;
      message += " (the database file is damaged or not a database)";
      break;
    case SQLITE_IOERR:
      code = StatusCode::kUnavailable;
      message += " (an I/O error on the volume holding " + (file.empty() ? "the database" : file) +
                 "; check the disk and the system log)";
      break;
    case SQLITE_PROTOCOL:
    case SQLITE_SCHEMA:
    case SQLITE_INTERRUPT:
      code = StatusCode::kUnavailable;
      break;
    case SQLITE_READONLY:
      // Not the request's fault and fixed by the operator, after which the
      // same request succeeds: UNAVAILABLE, so that clients keep it (the
      // cell PC spool moves FAILED_PRECONDITION batches to rejected/).
      code = StatusCode::kUnavailable;
      message += ReadOnlyHint(file, NotWritable(file));
      break;
    case SQLITE_PERM:
    case SQLITE_CANTOPEN:
    case SQLITE_AUTH:
      code = StatusCode::kFailedPrecondition;
      break;
    case SQLITE_TOOBIG:
      code = StatusCode::kInvalidArgument;
      break;
    default:  // SQLITE_ERROR, MISUSE, RANGE, MISMATCH, INTERNAL, ...
      code = StatusCode::kInternal;
      break;
  }
  Status status = Status(code, std::move(message)).set_engine_code(rc);
  if ((rc & 0xff) == SQLITE_FULL) status.set_reason(reason::kDiskFull);
  return status;
}

// --- Statement -------------------------------------------------------------

Statement::~Statement() {
  // sqlite3_finalize returns the error of the last step, which was already
  // reported; the statement is destroyed either way.
  (void)sqlite3_finalize(stmt_);
}

namespace {
Status BindResult(sqlite3* db, int rc, const char* sql, int index) {
  if (rc == SQLITE_OK) return OkStatus();
  return SqliteError(db, rc,
                     "bind parameter " + std::to_string(index) + " of [" + std::string(sql) + "]");
}
}  // namespace

Status Statement::BindOne(int index, int64_t value) {
  return BindResult(connection_->raw(), sqlite3_bind_int64(stmt_, index, value), sql_, index);
}

Status Statement::BindOne(int index, double value) {
  return BindResult(connection_->raw(), sqlite3_bind_double(stmt_, index, value), sql_, index);
}

Status Statement::BindOne(int index, std::string_view value) {
  // An empty view may have a null data(); bind a real empty string.
  const char* data = value.empty() ? "" : value.data();
  return BindResult(
      connection_->raw(),
      sqlite3_bind_text64(stmt_, index, data, value.size(), SQLITE_TRANSIENT, SQLITE_UTF8), sql_,
      index);
}

Status Statement::BindOne(int index, TextOrNull value) {
  if (value.text.empty()) return BindOne(index, std::nullopt);
  return BindOne(index, value.text);
}

Status Statement::BindOne(int index, std::nullopt_t) {
  return BindResult(connection_->raw(), sqlite3_bind_null(stmt_, index), sql_, index);
}

Status Statement::BindOne(int index, const std::optional<int64_t>& value) {
  if (!value.has_value()) return BindOne(index, std::nullopt);
  return BindOne(index, *value);
}

StatusOr<bool> Statement::Step() {
  if (column_error_) {
    return SqliteError(connection_->raw(), SQLITE_NOMEM,
                       "read column of [" + std::string(sql_) + "]");
  }
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return SqliteError(connection_->raw(), rc, "execute [" + std::string(sql_) + "]");
}

Status Statement::Run() {
  while (true) {
    StatusOr<bool> row = Step();
    if (!row.ok()) return row.status();
    if (!*row) return OkStatus();
  }
}

bool Statement::IsNull(int column) const {
  return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
}

int64_t Statement::Int64(int column) const { return sqlite3_column_int64(stmt_, column); }

double Statement::Double(int column) const { return sqlite3_column_double(stmt_, column); }

std::optional<int64_t> Statement::OptionalInt64(int column) const {
  if (IsNull(column)) return std::nullopt;
  return Int64(column);
}

std::string Statement::Text(int column) {
  const unsigned char* text = sqlite3_column_text(stmt_, column);
  if (text == nullptr) {
    if (!IsNull(column)) column_error_ = true;
    return std::string();
  }
  const int bytes = sqlite3_column_bytes(stmt_, column);
  return std::string(reinterpret_cast<const char*>(text), static_cast<size_t>(bytes));
}

Status Statement::CheckColumns() {
  if (!column_error_) return OkStatus();
  return SqliteError(connection_->raw(), SQLITE_NOMEM,
                     "read column of [" + std::string(sql_) + "]");
}

void Statement::Reset() {
  // sqlite3_reset repeats the last step's error (already reported);
  // clear_bindings always returns SQLITE_OK.
  (void)sqlite3_reset(stmt_);
  (void)sqlite3_clear_bindings(stmt_);
  column_error_ = false;
}

// --- Connection ------------------------------------------------------------

StatusOr<std::unique_ptr<Connection>> Connection::Open(const std::string& path,
                                                       const ConnectionOptions& options) {
  int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX;
  if (options.create_if_missing && !options.reader) flags |= SQLITE_OPEN_CREATE;
  const char* vfs = nullptr;  // the default
  if (options.gather_wal_writes) {
    if (const int registered = RegisterWalBufferVfs(); registered != SQLITE_OK) {
      return InternalError(std::string("register the WAL write-gathering VFS: ") +
                           sqlite3_errstr(registered))
          .set_engine_code(registered);
    }
    vfs = kWalBufferVfsName;
  }
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags, vfs);
  if (rc != SQLITE_OK) {
    Status error = SqliteError(db, rc, "open database file " + path);
    // SQLite's errno here is the one of its read-only retry (ENOENT for a
    // file it could not create), rarely the reason; a folder it may not
    // write is.
    if ((rc & 0xff) == SQLITE_CANTOPEN) {
      if (const std::string why = NotWritable(path); !why.empty()) {
        error = Status(error.code(), error.message() + " (" + why + ")")
                    .set_engine_code(error.engine_code());
      }
    }
    (void)sqlite3_close_v2(db);  // safe on null; frees a failed handle
    return error;
  }
  // SQLite silently opens a file it may not write read-only; the writer would
  // then start and fail on every write. Say so now, with the reason.
  if (!options.reader && sqlite3_db_readonly(db, "main") == 1) {
    const std::string why = NotWritable(path);
    std::string message = "open database file " + path +
                          " for writing: it is read-only for this process" +
                          (why.empty() ? "" : " (" + why + ")") +
                          "; the file, its folder (for the -wal and -shm files) and the volume "
                          "must be writable by the user the server runs as";
    (void)sqlite3_close_v2(db);
    return UnavailableError(std::move(message)).set_engine_code(SQLITE_READONLY);
  }
  std::unique_ptr<Connection> connection(new Connection(db));
  Status configured = connection->Configure(options);
  if (!configured.ok()) {
    return configured.Annotated(path);
  }
  return connection;
}

Status Connection::Configure(const ConnectionOptions& options) {
  int rc = sqlite3_extended_result_codes(db_, 1);
  if (rc != SQLITE_OK) return SqliteError(db_, rc, "enable extended codes");
  rc = sqlite3_busy_timeout(db_, options.busy_timeout_ms);
  if (rc != SQLITE_OK) return SqliteError(db_, rc, "set busy timeout");

  if (!options.reader) {
    // Persistent in the file; must run outside a transaction. Returns the
    // mode now in effect, which is "wal" only if the file system allows it.
    // Changing the mode of a new file while another connection opens it can
    // fail with SQLITE_BUSY without consulting the busy handler, so retry
    // within the busy timeout.
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::milliseconds(options.busy_timeout_ms);
    std::string mode;
    while (true) {
      Status error;
      {
        StatusOr<StatementRef> st = Prepare("PRAGMA journal_mode=WAL");
        if (!st.ok()) {
          error = st.status();
        } else {
          StatusOr<bool> row = (*st)->Step();
          if (row.ok()) {
            mode = *row ? (*st)->Text(0) : std::string();
            break;
          }
          error = row.status();
        }
      }
      const int primary = error.engine_code() & 0xff;
      if ((primary != SQLITE_BUSY && primary != SQLITE_LOCKED) ||
          std::chrono::steady_clock::now() >= deadline) {
        return error;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    if (mode != "wal") {
      return FailedPreconditionError("cannot enable WAL journal mode (got '" + mode +
                                     "'); put the database on a local file system");
    }
  }
  struct Setting {
    const char* set;
    const char* get;
    int64_t want;
    const char* what;
  };
  const Setting settings[] = {
      {"PRAGMA foreign_keys=ON", "PRAGMA foreign_keys", 1, "foreign_keys"},
      {"PRAGMA synchronous=FULL", "PRAGMA synchronous", 2, "synchronous"},
      {options.reader ? "PRAGMA query_only=ON" : "PRAGMA query_only=OFF", "PRAGMA query_only",
       options.reader ? 1 : 0, "query_only"},
  };
  for (const Setting& s : settings) {
    Status set = Exec(s.set, s.set);
    if (!set.ok()) return set;
    StatusOr<int64_t> got = QueryInt(s.get);
    if (!got.ok()) return got.status();
    if (*got != s.want) {
      return InternalError(std::string("SQLite did not accept ") + s.set + " (reads back " +
                           std::to_string(*got) + ")");
    }
  }
  return OkStatus();
}

Connection::~Connection() {
  cache_.clear();  // finalize every statement before closing
  const int rc = sqlite3_close(db_);
  if (rc != SQLITE_OK) {
    // Unfinalized statements would be a bug in this file; never leak the
    // handle silently.
    std::fprintf(stderr, "handclasp db: sqlite3_close failed: %s\n", sqlite3_errstr(rc));
    (void)sqlite3_close_v2(db_);
  }
}

StatusOr<StatementRef> Connection::Prepare(const char* sql) {
  auto it = cache_.find(sql);
  if (it == cache_.end()) {
    sqlite3_stmt* stmt = nullptr;
    const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt, nullptr);
    if (rc != SQLITE_OK) {
      (void)sqlite3_finalize(stmt);
      return SqliteError(db_, rc, "prepare [" + std::string(sql) + "]");
    }
    if (stmt == nullptr) {
      return InternalError("prepare [" + std::string(sql) + "]: empty statement");
    }
    it = cache_.emplace(sql, std::make_unique<Statement>(this, stmt, sql)).first;
  }
  return StatementRef(it->second.get());
}

Status Connection::Exec(const char* sql, std::string_view context) {
  char* errmsg = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &errmsg);
  sqlite3_free(errmsg);  // sqlite3_errmsg(db_) holds the same text
  if (rc != SQLITE_OK) return SqliteError(db_, rc, context);
  return OkStatus();
}

StatusOr<int64_t> Connection::QueryInt(const char* sql) {
  StatusOr<StatementRef> st = Prepare(sql);
  if (!st.ok()) return st.status();
  StatusOr<bool> row = (*st)->Step();
  if (!row.ok()) return row.status();
  if (!*row) {
    return InternalError("[" + std::string(sql) + "] returned no row");
  }
  return (*st)->Int64(0);
}

// --- Transaction -----------------------------------------------------------

StatusOr<Transaction> Transaction::Begin(Connection& connection, Mode mode) {
  const char* sql = mode == Mode::kWrite ? "BEGIN IMMEDIATE" : "BEGIN";
  StatusOr<StatementRef> st = connection.Prepare(sql);
  if (!st.ok()) return st.status();
  Status run = (*st)->Run();
  if (!run.ok()) return run;
  return Transaction(&connection);
}

Status Transaction::Commit() {
  if (connection_ == nullptr) {
    return InternalError("commit of a finished transaction");
  }
  Status run;
  {
    StatusOr<StatementRef> st = connection_->Prepare("COMMIT");
    if (!st.ok()) return st.status();  // destructor rolls back
    run = (*st)->Run();
  }
  if (!run.ok()) return run;  // destructor rolls back what is left
  connection_ = nullptr;
  return OkStatus();
}

Transaction::~Transaction() {
  if (connection_ == nullptr) return;
  sqlite3* db = connection_->raw();
  // Some errors (SQLITE_FULL, IOERR, NOMEM, BUSY in commit) make SQLite roll
  // back by itself; then there is nothing to do.
  if (sqlite3_get_autocommit(db) != 0) return;
  const int rc = sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK || sqlite3_get_autocommit(db) == 0) {
    connection_->MarkBroken();
  }
}

}  // namespace handclasp::db::internal
