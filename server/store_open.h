// Which store handclaspd serves from: `--db` is a SQLite file path (the
// embedded default) or a PostgreSQL URI ("postgresql://user@host:5432/db",
// db::Store::IsPostgresUri). The password of a PostgreSQL database never
// comes from the command line: a URI that carries one is refused, and it is
// read from --db-password-file or from libpq's own PGPASSFILE / ~/.pgpass.
#pragma once

#include <memory>
#include <string>

#include "core/status.h"
#include "db/store.h"

namespace handclasp::server {

struct StoreFlags {
  std::string db;             // --db
  std::string password_file;  // --db-password-file (PostgreSQL only)
  int pool_size = 16;         // --db-pool-size (PostgreSQL only)
  // --db-timeout-ms (PostgreSQL only): the longest a statement may run in the
  // database (statement_timeout), and so the longest a call waits on it.
  int timeout_ms = 30000;
  int max_group_writes = 256;  // --max-group-writes
};

// INVALID_ARGUMENT, naming the flag: a URI with a password in it, a password
// file given with a SQLite path, an unreadable or empty password file.
Status CheckStoreFlags(const StoreFlags& flags);

// The first line of --db-password-file's file (INVALID_ARGUMENT naming the
// flag when it cannot be read or is empty).
StatusOr<std::string> ReadPasswordFile(const std::string& path);

// Opens the store the flags name (creating a SQLite file's folder). The
// error names the database without its password.
StatusOr<std::unique_ptr<db::Store>> OpenStore(const StoreFlags& flags);

// The database for logs and messages: a SQLite path as given; a PostgreSQL
// URI with any password replaced by "***" and its query string dropped.
std::string DatabaseForLog(const std::string& db);

}  // namespace handclasp::server
