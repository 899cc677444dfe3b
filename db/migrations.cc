#include "db/migrations.h"

#include <string>

#include "db/sqlite_connection.h"

namespace handclasp::db::internal {
namespace {

// Times are INTEGER microseconds since the Unix epoch, UTC. Ids are
// allocated by the store (see db/store.h). The triggers make the history
// tables append-only at the SQLite level: there is no update path, not even
// through raw SQL.
constexpr const char* kMigration1 = R"sql(
CREATE TABLE cells (
  id            TEXT    NOT NULL PRIMARY KEY,
  display_name  TEXT    NOT NULL,
  description   TEXT    NOT NULL,
  robot1_name   TEXT    NOT NULL,
  robot1_model  TEXT    NOT NULL,
  robot1_mount  TEXT    NOT NULL CHECK (robot1_mount <> ''),
  robot1_tool_x REAL    NOT NULL,
  robot1_tool_y REAL    NOT NULL,
  robot1_tool_z REAL    NOT NULL,
  robot2_name   TEXT    NOT NULL,
  robot2_model  TEXT    NOT NULL,
  robot2_mount  TEXT    NOT NULL CHECK (robot2_mount <> ''),
  robot2_tool_x REAL    NOT NULL,
  robot2_tool_y REAL    NOT NULL,
  robot2_tool_z REAL    NOT NULL,
  created_by    TEXT    NOT NULL,
  create_time   INTEGER NOT NULL
) STRICT;

CREATE TABLE sessions (
  cell_id    TEXT    NOT NULL REFERENCES cells (id),
  id         INTEGER NOT NULL CHECK (id >= 1),
  state      INTEGER NOT NULL CHECK (state IN (1, 2)),  -- 1 OPEN, 2 CLOSED
  mount1     TEXT    NOT NULL CHECK (mount1 <> ''),
  mount2     TEXT    NOT NULL CHECK (mount2 <> ''),
  tool1_x    REAL    NOT NULL,
  tool1_y    REAL    NOT NULL,
  tool1_z    REAL    NOT NULL,
  tool2_x    REAL    NOT NULL,
  tool2_y    REAL    NOT NULL,
  tool2_z    REAL    NOT NULL,
  opened_by  TEXT    NOT NULL,
  open_time  INTEGER NOT NULL,
  close_time INTEGER,
  closed_by  TEXT,
  PRIMARY KEY (cell_id, id),
  CHECK ((state = 1) = (close_time IS NULL))
) STRICT;

CREATE TABLE points (
  cell_id     TEXT    NOT NULL,
  session_id  INTEGER NOT NULL,
  id          INTEGER NOT NULL CHECK (id >= 1),
  p1_x        REAL    NOT NULL,
  p1_y        REAL    NOT NULL,
  p1_z        REAL    NOT NULL,
  p2_x        REAL    NOT NULL,
  p2_y        REAL    NOT NULL,
  p2_z        REAL    NOT NULL,
  raw_pose1   TEXT    CHECK (raw_pose1 IS NULL OR json_valid(raw_pose1)),
  raw_pose2   TEXT    CHECK (raw_pose2 IS NULL OR json_valid(raw_pose2)),
  request_id  TEXT    NOT NULL,
  actor       TEXT    NOT NULL,
  source      TEXT    NOT NULL,
  create_time INTEGER NOT NULL,
  PRIMARY KEY (cell_id, session_id, id),
  FOREIGN KEY (cell_id, session_id) REFERENCES sessions (cell_id, id)
) STRICT;

-- One row per AddPoints batch that carried a request_id: the exactly-once
-- record. The batch created points first_point_id .. +point_count-1.
CREATE TABLE point_requests (
  cell_id        TEXT    NOT NULL,
  session_id     INTEGER NOT NULL,
  request_id     TEXT    NOT NULL CHECK (request_id <> ''),
  first_point_id INTEGER NOT NULL,
  point_count    INTEGER NOT NULL CHECK (point_count >= 1),
  create_time    INTEGER NOT NULL,
  PRIMARY KEY (cell_id, session_id, request_id),
  FOREIGN KEY (cell_id, session_id) REFERENCES sessions (cell_id, id)
) STRICT, WITHOUT ROWID;

-- Excluding a point is a one-way state change: a row here, never an update.
CREATE TABLE point_exclusions (
  cell_id        TEXT    NOT NULL,
  session_id     INTEGER NOT NULL,
  point_id       INTEGER NOT NULL,
  reason         TEXT    NOT NULL,
  actor          TEXT    NOT NULL,
  exclusion_time INTEGER NOT NULL,
  PRIMARY KEY (cell_id, session_id, point_id),
  FOREIGN KEY (cell_id, session_id, point_id)
    REFERENCES points (cell_id, session_id, id)
) STRICT, WITHOUT ROWID;

-- b1_T_b2: p1 = R p2 + t; R row-major r11..r33, t in mm.
CREATE TABLE calibrations (
  cell_id          TEXT    NOT NULL REFERENCES cells (id),
  version          INTEGER NOT NULL CHECK (version >= 1),
  session_id       INTEGER,
  r11 REAL NOT NULL, r12 REAL NOT NULL, r13 REAL NOT NULL,
  r21 REAL NOT NULL, r22 REAL NOT NULL, r23 REAL NOT NULL,
  r31 REAL NOT NULL, r32 REAL NOT NULL, r33 REAL NOT NULL,
  tx  REAL NOT NULL, ty  REAL NOT NULL, tz  REAL NOT NULL,
  qw  REAL NOT NULL, qx  REAL NOT NULL, qy  REAL NOT NULL, qz REAL NOT NULL,
  euler_z1_deg REAL NOT NULL, euler_y_deg REAL NOT NULL,
  euler_z2_deg REAL NOT NULL,
  model            TEXT    NOT NULL,
  estimator        TEXT    NOT NULL,
  options          TEXT    CHECK (options IS NULL OR json_valid(options)),
  point_ids        TEXT    NOT NULL CHECK (json_valid(point_ids)),
  point_count      INTEGER NOT NULL CHECK (point_count >= 0),
  point_set_sha256 TEXT    NOT NULL CHECK (length(point_set_sha256) = 64),
  residuals        TEXT    CHECK (residuals IS NULL OR json_valid(residuals)),
  uncertainty      TEXT    CHECK (uncertainty IS NULL OR
                                  json_valid(uncertainty)),
  diagnostics      TEXT    CHECK (diagnostics IS NULL OR
                                  json_valid(diagnostics)),
  solver_summary   TEXT    NOT NULL,
  author           TEXT    NOT NULL,
  create_time      INTEGER NOT NULL,
  PRIMARY KEY (cell_id, version),
  FOREIGN KEY (cell_id, session_id) REFERENCES sessions (cell_id, id)
) STRICT;

-- The append-only activation log. The active version of a cell is the
-- version of its highest seq; "active at T" is the latest event at or
-- before T.
CREATE TABLE activations (
  cell_id          TEXT    NOT NULL,
  seq              INTEGER NOT NULL CHECK (seq >= 1),
  version          INTEGER NOT NULL,
  activated_time   INTEGER NOT NULL,
  actor            TEXT    NOT NULL,
  reason           TEXT    NOT NULL,
  previous_version INTEGER,
  PRIMARY KEY (cell_id, seq),
  FOREIGN KEY (cell_id, version) REFERENCES calibrations (cell_id, version)
) STRICT;

CREATE TABLE rejections (
  cell_id     TEXT    NOT NULL,
  version     INTEGER NOT NULL,
  reject_time INTEGER NOT NULL,
  actor       TEXT    NOT NULL,
  reason      TEXT    NOT NULL,
  PRIMARY KEY (cell_id, version),
  FOREIGN KEY (cell_id, version) REFERENCES calibrations (cell_id, version)
) STRICT, WITHOUT ROWID;

-- Nothing is ever deleted; history is never rewritten.
CREATE TRIGGER cells_no_delete BEFORE DELETE ON cells BEGIN
  SELECT RAISE(ABORT, 'cells are never deleted');
END;
CREATE TRIGGER cells_fixed_identity BEFORE UPDATE OF id, create_time ON cells
BEGIN
  SELECT RAISE(ABORT, 'a cell''s id and create_time never change');
END;

CREATE TRIGGER sessions_no_delete BEFORE DELETE ON sessions BEGIN
  SELECT RAISE(ABORT, 'sessions are never deleted');
END;
CREATE TRIGGER sessions_fixed_fields BEFORE UPDATE OF
  cell_id, id, mount1, mount2, tool1_x, tool1_y, tool1_z,
  tool2_x, tool2_y, tool2_z, opened_by, open_time ON sessions
BEGIN
  SELECT RAISE(ABORT, 'a session''s recorded setup never changes');
END;
CREATE TRIGGER sessions_close_once BEFORE UPDATE OF state, close_time,
  closed_by ON sessions
WHEN OLD.state <> 1 OR NEW.state <> 2
BEGIN
  SELECT RAISE(ABORT, 'a session can only go from OPEN to CLOSED, once');
END;

CREATE TRIGGER points_no_update BEFORE UPDATE ON points BEGIN
  SELECT RAISE(ABORT, 'points are immutable; exclude a point instead');
END;
CREATE TRIGGER points_no_delete BEFORE DELETE ON points BEGIN
  SELECT RAISE(ABORT, 'points are never deleted; exclude a point instead');
END;
CREATE TRIGGER point_requests_no_update BEFORE UPDATE ON point_requests BEGIN
  SELECT RAISE(ABORT, 'point requests are append-only');
END;
CREATE TRIGGER point_requests_no_delete BEFORE DELETE ON point_requests BEGIN
  SELECT RAISE(ABORT, 'point requests are append-only');
END;
CREATE TRIGGER point_exclusions_no_update BEFORE UPDATE ON point_exclusions
BEGIN
  SELECT RAISE(ABORT, 'point exclusions are append-only');
END;
CREATE TRIGGER point_exclusions_no_delete BEFORE DELETE ON point_exclusions
BEGIN
  SELECT RAISE(ABORT, 'point exclusions are append-only');
END;

CREATE TRIGGER calibrations_no_update BEFORE UPDATE ON calibrations BEGIN
  SELECT RAISE(ABORT, 'calibrations are immutable; store a new version');
END;
CREATE TRIGGER calibrations_no_delete BEFORE DELETE ON calibrations BEGIN
  SELECT RAISE(ABORT, 'calibrations are immutable and never deleted');
END;
CREATE TRIGGER calibrations_version_in_order BEFORE INSERT ON calibrations
WHEN NEW.version <> 1 + coalesce((SELECT max(version) FROM calibrations
                                  WHERE cell_id = NEW.cell_id), 0)
BEGIN
  SELECT RAISE(ABORT, 'calibration versions are allocated 1, 2, 3 per cell');
END;
CREATE TRIGGER calibrations_time_in_order BEFORE INSERT ON calibrations
WHEN NEW.create_time < (SELECT create_time FROM calibrations
                        WHERE cell_id = NEW.cell_id
                        ORDER BY version DESC LIMIT 1)
BEGIN
  SELECT RAISE(ABORT, 'calibration create times never decrease per cell');
END;

CREATE TRIGGER activations_no_update BEFORE UPDATE ON activations BEGIN
  SELECT RAISE(ABORT, 'the activation log is append-only');
END;
CREATE TRIGGER activations_no_delete BEFORE DELETE ON activations BEGIN
  SELECT RAISE(ABORT, 'the activation log is append-only');
END;
CREATE TRIGGER activations_in_order BEFORE INSERT ON activations
WHEN NEW.seq <> 1 + coalesce((SELECT max(seq) FROM activations
                              WHERE cell_id = NEW.cell_id), 0)
  OR NEW.activated_time < (SELECT activated_time FROM activations
                           WHERE cell_id = NEW.cell_id
                           ORDER BY seq DESC LIMIT 1)
  OR NEW.previous_version IS NOT (SELECT version FROM activations
                                  WHERE cell_id = NEW.cell_id
                                  ORDER BY seq DESC LIMIT 1)
BEGIN
  SELECT RAISE(ABORT, 'activation events are appended in seq and time order');
END;
CREATE TRIGGER activations_not_rejected BEFORE INSERT ON activations
WHEN EXISTS (SELECT 1 FROM rejections
             WHERE cell_id = NEW.cell_id AND version = NEW.version)
BEGIN
  SELECT RAISE(ABORT, 'a rejected calibration cannot be activated');
END;

CREATE TRIGGER rejections_no_update BEFORE UPDATE ON rejections BEGIN
  SELECT RAISE(ABORT, 'the rejection log is append-only');
END;
CREATE TRIGGER rejections_no_delete BEFORE DELETE ON rejections BEGIN
  SELECT RAISE(ABORT, 'the rejection log is append-only');
END;
CREATE TRIGGER rejections_not_active BEFORE INSERT ON rejections
WHEN NEW.version IS (SELECT version FROM activations
                     WHERE cell_id = NEW.cell_id
                     ORDER BY seq DESC LIMIT 1)
BEGIN
  SELECT RAISE(ABORT, 'the active calibration cannot be rejected');
END;
)sql";

// History ("newest first", time windows) and "active at T" stay index
// lookups on a cell with 10,000 versions in a file with a million.
constexpr const char* kMigration2 = R"sql(
CREATE INDEX calibrations_by_time
  ON calibrations (cell_id, create_time, version);
CREATE INDEX activations_by_time
  ON activations (cell_id, activated_time, seq);
CREATE INDEX activations_by_version
  ON activations (cell_id, version);
)sql";

constexpr const char* kMigration3 = R"sql(
ALTER TABLE calibrations ADD COLUMN label TEXT NOT NULL DEFAULT '';
ALTER TABLE sessions ADD COLUMN description TEXT NOT NULL DEFAULT '';
CREATE TRIGGER sessions_fixed_description BEFORE UPDATE OF description
  ON sessions
BEGIN
  SELECT RAISE(ABORT, 'a session''s description never changes');
END;
)sql";

// The audit log: every change, who made it, when and from where. Written by
// the store in the change's own transaction; append-only like the history.
// Changes made before this schema are recorded from the tables that already
// hold their actor and time, in time order, with an unknown peer.
constexpr const char* kMigration4 = R"sql(
CREATE TABLE audit_events (
  seq        INTEGER PRIMARY KEY,
  cell_id    TEXT    NOT NULL,
  event_time INTEGER NOT NULL,
  actor      TEXT    NOT NULL,
  peer       TEXT    NOT NULL,
  action     TEXT    NOT NULL,
  resource   TEXT    NOT NULL,
  details    TEXT    NOT NULL CHECK (json_valid(details))
) STRICT;
CREATE INDEX audit_events_by_cell ON audit_events (cell_id, seq);
CREATE TRIGGER audit_events_no_update BEFORE UPDATE ON audit_events BEGIN
  SELECT RAISE(ABORT, 'the audit log is append-only');
END;
CREATE TRIGGER audit_events_no_delete BEFORE DELETE ON audit_events BEGIN
  SELECT RAISE(ABORT, 'the audit log is append-only');
END;

INSERT INTO audit_events (cell_id, event_time, actor, peer, action, resource,
                          details)
SELECT cell_id, t, actor, peer, action, resource, details FROM (
  SELECT id AS cell_id, create_time AS t, 0 AS k, created_by AS actor,
         'unknown (before schema 4)' AS peer, 'CreateCell' AS action,
         'cells/' || id AS resource,
         json_object('robot1_mount', robot1_mount,
                     'robot2_mount', robot2_mount) AS details
    FROM cells
  UNION ALL
  SELECT cell_id, open_time, 1, opened_by, 'unknown (before schema 4)',
         'CreateSession', 'cells/' || cell_id || '/sessions/' || id,
         json_object('mount1', mount1, 'mount2', mount2)
    FROM sessions
  UNION ALL
  SELECT cell_id, min(create_time), 2, actor, source, 'AddPoints',
         'cells/' || cell_id || '/sessions/' || session_id,
         json_object('points', count(*), 'first_point', min(id),
                     'request_id', request_id, 'source', source)
    FROM points GROUP BY cell_id, session_id, request_id, create_time, actor,
                         source
  UNION ALL
  SELECT cell_id, exclusion_time, 3, actor, 'unknown (before schema 4)',
         'ExcludePoint',
         'cells/' || cell_id || '/sessions/' || session_id || '/points/' ||
             point_id,
         json_object('reason', reason)
    FROM point_exclusions
  UNION ALL
  SELECT cell_id, create_time, 4, author, 'unknown (before schema 4)',
         'CreateCalibration', 'cells/' || cell_id || '/calibrations/' || version,
         json_object('version', version, 'session', session_id,
                     'estimator', estimator, 'model', model,
                     'points', point_count, 'label', label)
    FROM calibrations
  UNION ALL
  SELECT cell_id, activated_time, 5, actor, 'unknown (before schema 4)',
         'ActivateCalibration',
         'cells/' || cell_id || '/calibrations/' || version,
         json_object('version', version, 'previous_version', previous_version,
                     'sequence', seq, 'reason', reason)
    FROM activations
  UNION ALL
  SELECT cell_id, reject_time, 6, actor, 'unknown (before schema 4)',
         'RejectCalibration', 'cells/' || cell_id || '/calibrations/' || version,
         json_object('version', version, 'reason', reason)
    FROM rejections
  UNION ALL
  SELECT cell_id, close_time, 7, closed_by, 'unknown (before schema 4)',
         'CloseSession', 'cells/' || cell_id || '/sessions/' || id, '{}'
    FROM sessions WHERE close_time IS NOT NULL
) ORDER BY t, k;
)sql";

// The request log: the exactly-once record of the writes a job may retry
// besides AddPoints (point_requests). One row per request id per cell,
// written in the transaction of the write it guards, so a retry after a
// crash between commit and answer finds it. `content_sha256` is the
// caller's hash of the request without its id; `content_fields` (a JSON
// object of per-field digests) only names what differs when an id is reused;
// `resource` and `result_key` say what the first call made or acted on.
// Append-only like the history.
constexpr const char* kMigration5 = R"sql(
CREATE TABLE request_log (
  cell_id        TEXT    NOT NULL REFERENCES cells (id),
  request_id     TEXT    NOT NULL
                   CHECK (request_id <> '' AND length(request_id) <= 128),
  method         TEXT    NOT NULL
                   CHECK (method IN ('CreateSession', 'CloseSession',
                                     'ExcludePoint', 'SolveSession',
                                     'ActivateCalibration',
                                     'RejectCalibration')),
  content_sha256 TEXT    NOT NULL CHECK (length(content_sha256) = 64),
  content_fields TEXT    NOT NULL CHECK (json_valid(content_fields)),
  resource       TEXT    NOT NULL,
  result_key     INTEGER NOT NULL CHECK (result_key >= 1),
  create_time    INTEGER NOT NULL,
  PRIMARY KEY (cell_id, request_id)
) STRICT, WITHOUT ROWID;
CREATE TRIGGER request_log_no_update BEFORE UPDATE ON request_log BEGIN
  SELECT RAISE(ABORT, 'the request log is append-only');
END;
CREATE TRIGGER request_log_no_delete BEFORE DELETE ON request_log BEGIN
  SELECT RAISE(ABORT, 'the request log is append-only');
END;
)sql";

// 6: the tool offsets estimated with the base frame (JSON, NULL when none).
constexpr const char* kMigration6 = R"sql(
ALTER TABLE calibrations ADD COLUMN tool_offsets TEXT
  CHECK (tool_offsets IS NULL OR json_valid(tool_offsets));
)sql";

constexpr const char* kMigrations[] = {kMigration1, kMigration2, kMigration3,
                                       kMigration4, kMigration5, kMigration6};
static_assert(sizeof(kMigrations) / sizeof(kMigrations[0]) == kLatestSchemaVersion);

StatusOr<int64_t> QueryInt(sqlite3* db, const char* sql) {
  sqlite3_stmt* stmt = nullptr;
  int rc = sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr);
  if (rc != SQLITE_OK) {
    (void)sqlite3_finalize(stmt);
    return SqliteError(db, rc, sql);
  }
  rc = sqlite3_step(stmt);
  if (rc != SQLITE_ROW) {
    Status error = rc == SQLITE_DONE ? InternalError(std::string(sql) + " returned no row")
                                     : SqliteError(db, rc, sql);
    (void)sqlite3_finalize(stmt);
    return error;
  }
  const int64_t value = sqlite3_column_int64(stmt, 0);
  rc = sqlite3_finalize(stmt);
  if (rc != SQLITE_OK) return SqliteError(db, rc, sql);
  return value;
}

Status Exec(sqlite3* db, const std::string& sql, const std::string& context) {
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) return SqliteError(db, rc, context);
  return OkStatus();
}

// Rolls back an open transaction unless released.
class RollbackGuard {
 public:
  explicit RollbackGuard(sqlite3* db) : db_(db) {}
  ~RollbackGuard() {
    if (db_ != nullptr && sqlite3_get_autocommit(db_) == 0) {
      (void)sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    }
  }
  void Release() { db_ = nullptr; }

 private:
  sqlite3* db_;
};

Status CheckCompatible(sqlite3* db, int64_t version, int64_t app_id) {
  if (version > kLatestSchemaVersion) {
    return FailedPreconditionError("database schema version " + std::to_string(version) +
                                   " is newer than this handclaspd (supports up to " +
                                   std::to_string(kLatestSchemaVersion) + "); upgrade handclaspd");
  }
  if (version < 0) {
    return FailedPreconditionError("database schema version " + std::to_string(version) +
                                   " is invalid; this is not a handclasp database");
  }
  if (app_id != kApplicationId && (app_id != 0 || version != 0)) {
    return FailedPreconditionError("the file is not a handclasp database (application_id " +
                                   std::to_string(app_id) + ", schema version " +
                                   std::to_string(version) + ")");
  }
  return OkStatus();
}

// Migration `to` (from to-1), in its own write transaction. Re-reads the
// version under the write lock, so two processes opening one file at once
// never apply a step twice.
Status ApplyOne(sqlite3* db, int to) {
  const std::string step = "migration " + std::to_string(to);
  Status begin = Exec(db, "BEGIN IMMEDIATE", step + ": begin");
  if (!begin.ok()) return begin;
  RollbackGuard guard(db);

  StatusOr<int64_t> version = QueryInt(db, "PRAGMA user_version");
  if (!version.ok()) return version.status();
  StatusOr<int64_t> app_id = QueryInt(db, "PRAGMA application_id");
  if (!app_id.ok()) return app_id.status();
  Status compatible = CheckCompatible(db, *version, *app_id);
  if (!compatible.ok()) return compatible;

  if (*version < to) {
    if (*version != to - 1) {
      return InternalError(step + ": file is at version " + std::to_string(*version));
    }
    if (to == 1) {
      StatusOr<int64_t> objects = QueryInt(db, "SELECT count(*) FROM sqlite_schema");
      if (!objects.ok()) return objects.status();
      if (*objects != 0) {
        return FailedPreconditionError(
            "the file is not a handclasp database (it has "
            "tables but no handclasp schema version)");
      }
      Status id = Exec(db, "PRAGMA application_id=" + std::to_string(kApplicationId),
                       step + ": set application_id");
      if (!id.ok()) return id;
    }
    Status apply = Exec(db, kMigrations[to - 1], step);
    if (!apply.ok()) return apply;
    Status set = Exec(db, "PRAGMA user_version=" + std::to_string(to), step + ": set user_version");
    if (!set.ok()) return set;
  }
  Status commit = Exec(db, "COMMIT", step + ": commit");
  if (!commit.ok()) return commit;
  guard.Release();
  return OkStatus();
}

}  // namespace

Status MigrateTo(sqlite3* db, int target) {
  if (target < 0 || target > kLatestSchemaVersion) {
    return InternalError("no schema version " + std::to_string(target));
  }
  StatusOr<int64_t> version = QueryInt(db, "PRAGMA user_version");
  if (!version.ok()) return version.status();
  StatusOr<int64_t> app_id = QueryInt(db, "PRAGMA application_id");
  if (!app_id.ok()) return app_id.status();
  Status compatible = CheckCompatible(db, *version, *app_id);
  if (!compatible.ok()) return compatible;
  for (int to = static_cast<int>(*version) + 1; to <= target; ++to) {
    Status step = ApplyOne(db, to);
    if (!step.ok()) return step;
  }
  return OkStatus();
}

Status Migrate(sqlite3* db) { return MigrateTo(db, kLatestSchemaVersion); }

}  // namespace handclasp::db::internal
