// Maintenance of a SQLite store file, for `handclaspd backup` and
// `handclaspd verify-store` (server/backup.h): an online copy and a check of
// everything the store promises about its history. Both work on a file that a
// running handclaspd is serving, without stopping its writes (WAL: a reader
// never blocks the writer).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/status.h"

namespace handclasp::db {

struct BackupOptions {
  // Pages copied per sqlite3_backup_step (4 KiB each): small steps keep each
  // step short; the whole copy still reads one snapshot (see BackupSqlite).
  int pages_per_step = 64;
  // Pause between steps, to spread the copy's reads out on a busy disk
  // (SQLite's own example sleeps 250 ms); 0 = none.
  int step_sleep_ms = 0;
  // Called after every step with the pages left and the total.
  std::function<void(int remaining, int total)> progress;
};

struct BackupResult {
  int64_t pages = 0;
  int64_t bytes = 0;
  int steps = 0;
};

// Copies the store at `from` into the new file `to` with SQLite's online
// backup API. The copy is one consistent snapshot: a read transaction is held
// on the source for the whole copy, so it holds exactly the writes committed
// before the copy started (and the steps never restart, however busy the
// writer is). The copy goes to `to`.partial, is made durable, then renamed to
// `to`, so `to` is never a half copy. kNotFound: no `from`. kAlreadyExists:
// `to` exists (never overwritten). kFailedPrecondition: `from` is not a
// handclasp store. Engine errors as in the store.
StatusOr<BackupResult> BackupSqlite(const std::string& from, const std::string& to,
                                    const BackupOptions& options = {});

// One problem verify-store found.
struct VerifyFinding {
  std::string check;     // "integrity_check", "calibration_numbering", "point_set_sha256", ...
  std::string resource;  // "cells/c1/calibrations/3", or "" for the whole file
  std::string detail;    // what is wrong, in words
};

// A point of a calibration's point set, in the calibration's order.
struct PointSetEntry {
  std::string name;  // cells/{cell}/sessions/{session}/points/{point}
  std::array<double, 3> p1_mm{0, 0, 0};
  std::array<double, 3> p2_mm{0, 0, 0};
};
// The point_set_sha256 of a point set (64 lowercase hex digits). The server
// defines it (server/solve.h, PointSetContent), so verify takes it as an
// argument: the store knows nothing of hashing.
using PointSetHasher = std::function<std::string(const std::vector<PointSetEntry>&)>;

struct VerifyReport {
  std::vector<VerifyFinding> findings;  // empty: the file is clean
  int64_t cells = 0;
  int64_t sessions = 0;
  int64_t points = 0;
  int64_t calibrations = 0;
  int64_t activations = 0;
};

// Checks the store at `path` (read only): SQLite's integrity_check and
// foreign_key_check; gapless numbering from 1 of sessions and calibrations
// per cell, points per session and activation events per cell; the
// activation log's chain (each event's previous_version is the version of the
// event before it, times never decrease, no activation of a version after it
// was rejected, the active version not rejected); calibration create times
// in version order; each calibration's point list (count, every point in its
// session) and its point_set_sha256 recomputed from the stored points. A
// finding is not an error: the call fails only when the file cannot be read
// as a handclasp store at all (kNotFound, kFailedPrecondition for another
// application or schema, kDataLoss).
StatusOr<VerifyReport> VerifySqlite(const std::string& path, const PointSetHasher& hasher);

}  // namespace handclasp::db
