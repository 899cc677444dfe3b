// Moving a store from SQLite to PostgreSQL (`handclaspd migrate-store`,
// server/migrate_command.h): every row of every table of a handclasp SQLite
// file copied into an empty PostgreSQL database, with the same ids, numbers,
// times and contents, in ONE PostgreSQL transaction, verified before it
// commits. See db/README.md, "Moving a store to PostgreSQL".
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/status.h"
#include "db/backup.h"

namespace handclasp::db {

struct MigrateOptions {
  // The PostgreSQL password (--db-password-file); empty: libpq's own
  // (PGPASSFILE, ~/.pgpass). Never logged.
  std::string password;
  // How long the copy waits for the target's table locks (a server running
  // on the target holds them only for the length of its own transactions).
  int lock_timeout_ms = 10000;
  // libpq connect_timeout; the copy itself has no statement timeout (a large
  // store takes minutes).
  int connect_timeout_ms = 5000;
  // Called once per table after its rows were sent: the table and its rows.
  std::function<void(const std::string& table, int64_t rows)> progress;
};

// One table of the copy.
struct MigratedTable {
  std::string table;
  int64_t source_rows = 0;  // counted in the source snapshot
  int64_t target_rows = 0;  // counted in the target, inside the copy's transaction
};

struct MigrateReport {
  // The source's schema version before the copy; below
  // `source_schema_after` when the file was migrated first (Store::OpenSqlite).
  int64_t source_schema_before = 0;
  int64_t source_schema_after = 0;
  std::vector<MigratedTable> tables;  // in copy order
  // Calibrations whose point_set_sha256, recomputed from the target's
  // points, equals the one the source stored (imported results, which have
  // no point set, are counted as checked when their point list is empty).
  int64_t calibrations_verified = 0;
  // Sequences advanced past the copied values ("audit_events.seq -> 812").
  std::vector<std::string> sequences;
  // Empty when the copy verified; otherwise the copy was rolled back and the
  // target is as empty as before.
  std::vector<VerifyFinding> findings;
  double seconds = 0;  // wall time of the whole command, open to commit
  bool committed = false;
};

// Copies the handclasp SQLite store at `sqlite_path` into the PostgreSQL
// database `postgres_uri`:
//  1. The source must be a handclasp file (application_id and a schema
//     version; kFailedPrecondition otherwise, kNotFound when missing). A file
//     at an older schema is first brought to the latest one by
//     Store::OpenSqlite, exactly as handclaspd's start would.
//  2. The target must hold no row in any handclasp table
//     (kFailedPrecondition "not empty", nothing changed). Its schema is
//     created or brought up to date by Store::OpenPostgres.
//  3. In one PostgreSQL transaction that locks the handclasp tables: checks
//     again that they are empty, copies every table (multi-row INSERTs, rows
//     in key order so that the history triggers accept them: calibrations by
//     version, activations by seq, activations before rejections), advances
//     every sequence past the copied values, then verifies the copy (row
//     counts equal per table; every calibration's point-set hash recomputed
//     with `hasher` from the target's points equals the source's). Only a
//     clean verification commits; with findings the transaction is rolled
//     back and the report carries them (the call itself succeeds).
// The source is read in one SQLite read snapshot; the copy holds what was
// committed when it started. Stop handclaspd on the file first: writes made
// to it afterwards are not in the copy.
StatusOr<MigrateReport> MigrateSqliteToPostgres(const std::string& sqlite_path,
                                                const std::string& postgres_uri,
                                                const PointSetHasher& hasher,
                                                const MigrateOptions& options = {});

}  // namespace handclasp::db
