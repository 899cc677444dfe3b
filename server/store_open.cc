#include "server/store_open.h"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>

namespace handclasp::server {
namespace {

// "postgresql://user:secret@host/db" -> the position of ":secret" (the
// user-info part before '@' holds a ':'), or npos.
size_t PasswordStart(const std::string& uri) {
  const size_t scheme_end = uri.find("://");
  if (scheme_end == std::string::npos) return std::string::npos;
  const size_t authority = scheme_end + 3;
  const size_t authority_end = uri.find_first_of("/?", authority);
  const size_t at = uri.rfind('@', authority_end == std::string::npos ? uri.size() : authority_end);
  if (at == std::string::npos || at < authority) return std::string::npos;
  const size_t colon = uri.find(':', authority);
  return colon != std::string::npos && colon < at ? colon : std::string::npos;
}

bool HasPasswordParameter(const std::string& uri) {
  const size_t query = uri.find('?');
  if (query == std::string::npos) return false;
  std::string params = "&" + uri.substr(query + 1);
  return params.find("&password=") != std::string::npos;
}

}  // namespace

StatusOr<std::string> ReadPasswordFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return InvalidArgumentError("--db-password-file: cannot read " + path);
  }
  std::string password;
  std::getline(in, password);
  if (!password.empty() && password.back() == '\r') password.pop_back();
  if (password.empty()) {
    return InvalidArgumentError("--db-password-file: " + path +
                                " is empty; its first line is the password");
  }
  return password;
}

std::string DatabaseForLog(const std::string& db) {
  if (!db::Store::IsPostgresUri(db)) return db;
  std::string shown = db.substr(0, db.find('?'));
  const size_t colon = PasswordStart(shown);
  if (colon != std::string::npos) {
    const size_t at = shown.find('@', colon);
    shown.replace(colon + 1, at - colon - 1, "***");
  }
  return shown;
}

Status CheckStoreFlags(const StoreFlags& flags) {
  if (flags.db.empty()) return InvalidArgumentError("--db: give a SQLite file or a PostgreSQL URI");
  if (!db::Store::IsPostgresUri(flags.db)) {
    if (!flags.password_file.empty()) {
      return InvalidArgumentError(
          "--db-password-file is for a PostgreSQL --db (postgresql://...); --db " + flags.db +
          " is a SQLite file");
    }
    return OkStatus();
  }
  if (PasswordStart(flags.db) != std::string::npos || HasPasswordParameter(flags.db)) {
    return InvalidArgumentError(
        "--db: the PostgreSQL URI carries a password; a command line is visible to every local "
        "user (ps), so give the password in --db-password-file or PGPASSFILE instead");
  }
  if (flags.pool_size < 1) return InvalidArgumentError("--db-pool-size must be at least 1");
  return OkStatus();
}

StatusOr<std::unique_ptr<db::Store>> OpenStore(const StoreFlags& flags) {
  if (Status s = CheckStoreFlags(flags); !s.ok()) return s;
  if (db::Store::IsPostgresUri(flags.db)) {
    db::PostgresOptions options;
    options.pool_size = flags.pool_size;
    options.statement_timeout_ms = flags.timeout_ms;
    options.max_group_writes = flags.max_group_writes;
    if (!flags.password_file.empty()) {
      StatusOr<std::string> password = ReadPasswordFile(flags.password_file);
      if (!password.ok()) return password.status();
      options.password = std::move(*password);
    }
    return db::Store::OpenPostgres(flags.db, options);
  }
  const std::filesystem::path folder = std::filesystem::path(flags.db).parent_path();
  if (!folder.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(folder, ec);
    if (ec) {
      return UnavailableError("cannot create the database folder " + folder.string() + ": " +
                              ec.message());
    }
  }
  db::SqliteOptions options;
  options.max_group_writes = flags.max_group_writes;
  return db::Store::OpenSqlite(flags.db, options);
}

}  // namespace handclasp::server
