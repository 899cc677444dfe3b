// Internal to db/: the numbered schema migrations. Migration N takes
// PRAGMA user_version from N-1 to N in one BEGIN IMMEDIATE transaction.
// A file with a user_version above kLatestSchemaVersion is refused.
#pragma once

#include <sqlite3.h>

#include "core/status.h"

namespace handclasp::db::internal {

// 1: core schema (tables, keys, immutability triggers)
// 2: indexes for history and "active at T" queries
// 3: calibrations.label and sessions.description
// 4: the append-only audit_events table, back-filled from the history
// 5: the append-only request_log (exactly-once of the retryable writes)
inline constexpr int kLatestSchemaVersion = 6;

// PRAGMA application_id of a handclasp file ("HCLP").
inline constexpr int kApplicationId = 0x48434C50;

// Brings the file to kLatestSchemaVersion. kFailedPrecondition if the file
// is newer than this binary or is some other application's database.
Status Migrate(sqlite3* db);

// Test hook: applies migrations up to `version` only (must be between the
// file's current version and kLatestSchemaVersion), with the same checks.
Status MigrateTo(sqlite3* db, int version);

}  // namespace handclasp::db::internal
