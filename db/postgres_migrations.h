// Internal to db/: the numbered schema of the PostgreSQL engine, kept in the
// database itself (table handclasp_schema: the application marker and the
// version). Each step runs in one transaction under
// pg_advisory_xact_lock(kPgMigrationLockKey) and re-reads the version under
// that lock, so two servers starting together apply each step once.
#pragma once

#include <cstdint>
#include <pqxx/pqxx>

#include "core/status.h"

namespace handclasp::db::internal {

// 1: the tables, keys, checks, indexes and the history triggers; 2: the
// AddPoints function (handclasp_add_points).
inline constexpr int kLatestPgSchemaVersion = 2;

// The advisory lock of the migrations: "HCLP", as SQLite's application_id.
inline constexpr int64_t kPgMigrationLockKey = 0x48434C50;

// Brings the database to kLatestPgSchemaVersion (or `target`, a test
// hook). kFailedPrecondition ("upgrade handclaspd") for a newer schema, and
// for a database that holds tables but is not a handclasp one; neither is
// changed.
Status PgMigrate(pqxx::connection& c, int target = kLatestPgSchemaVersion);

// The schema version the database holds (0: none yet).
StatusOr<int64_t> PgSchemaVersion(pqxx::connection& c);

}  // namespace handclasp::db::internal
