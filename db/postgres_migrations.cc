#include "db/postgres_migrations.h"

#include <string>

#include "db/postgres_pool.h"

namespace handclasp::db::internal {
namespace {

// The tables mirror the SQLite schema (db/migrations.cc, schema 6) column
// for column: times are BIGINT microseconds since the Unix epoch, UTC; JSON
// columns are TEXT checked to parse as json. The store allocates every id
// (max + 1 under the cell's row lock, db/postgres_store.h); the triggers
// below refuse anything else, and make the history append-only even for raw
// SQL: no UPDATE, no DELETE, no TRUNCATE. Their errors are SQLSTATE 23000
// (integrity_constraint_violation), which the store maps to
// FAILED_PRECONDITION like SQLite's constraint errors.
constexpr const char* kPgMigration1 = R"sql(
CREATE TABLE handclasp_schema (
  application TEXT   NOT NULL PRIMARY KEY CHECK (application = 'handclasp'),
  version     BIGINT NOT NULL CHECK (version >= 1)
);

CREATE TABLE cells (
  id            TEXT COLLATE "C" NOT NULL PRIMARY KEY,  -- byte order, as SQLite
  display_name  TEXT             NOT NULL,
  description   TEXT             NOT NULL,
  robot1_name   TEXT             NOT NULL,
  robot1_model  TEXT             NOT NULL,
  robot1_mount  TEXT             NOT NULL CHECK (robot1_mount <> ''),
  robot1_tool_x DOUBLE PRECISION NOT NULL,
  robot1_tool_y DOUBLE PRECISION NOT NULL,
  robot1_tool_z DOUBLE PRECISION NOT NULL,
  robot2_name   TEXT             NOT NULL,
  robot2_model  TEXT             NOT NULL,
  robot2_mount  TEXT             NOT NULL CHECK (robot2_mount <> ''),
  robot2_tool_x DOUBLE PRECISION NOT NULL,
  robot2_tool_y DOUBLE PRECISION NOT NULL,
  robot2_tool_z DOUBLE PRECISION NOT NULL,
  created_by    TEXT             NOT NULL,
  create_time   BIGINT           NOT NULL
);

CREATE TABLE sessions (
  cell_id     TEXT             NOT NULL REFERENCES cells (id),
  id          BIGINT           NOT NULL CHECK (id >= 1),
  state       BIGINT           NOT NULL CHECK (state IN (1, 2)),  -- 1 OPEN, 2 CLOSED
  description TEXT             NOT NULL DEFAULT '',
  mount1      TEXT             NOT NULL CHECK (mount1 <> ''),
  mount2      TEXT             NOT NULL CHECK (mount2 <> ''),
  tool1_x     DOUBLE PRECISION NOT NULL,
  tool1_y     DOUBLE PRECISION NOT NULL,
  tool1_z     DOUBLE PRECISION NOT NULL,
  tool2_x     DOUBLE PRECISION NOT NULL,
  tool2_y     DOUBLE PRECISION NOT NULL,
  tool2_z     DOUBLE PRECISION NOT NULL,
  opened_by   TEXT             NOT NULL,
  open_time   BIGINT           NOT NULL,
  close_time  BIGINT,
  closed_by   TEXT,
  PRIMARY KEY (cell_id, id),
  CHECK ((state = 1) = (close_time IS NULL))
);

CREATE TABLE points (
  cell_id     TEXT             NOT NULL,
  session_id  BIGINT           NOT NULL,
  id          BIGINT           NOT NULL CHECK (id >= 1),
  p1_x        DOUBLE PRECISION NOT NULL,
  p1_y        DOUBLE PRECISION NOT NULL,
  p1_z        DOUBLE PRECISION NOT NULL,
  p2_x        DOUBLE PRECISION NOT NULL,
  p2_y        DOUBLE PRECISION NOT NULL,
  p2_z        DOUBLE PRECISION NOT NULL,
  raw_pose1   TEXT CHECK (raw_pose1 IS NULL OR raw_pose1::json IS NOT NULL),
  raw_pose2   TEXT CHECK (raw_pose2 IS NULL OR raw_pose2::json IS NOT NULL),
  request_id  TEXT             NOT NULL,
  actor       TEXT             NOT NULL,
  source      TEXT             NOT NULL,
  create_time BIGINT           NOT NULL,
  PRIMARY KEY (cell_id, session_id, id),
  FOREIGN KEY (cell_id, session_id) REFERENCES sessions (cell_id, id)
);

-- One row per AddPoints batch that carried a request_id: the exactly-once
-- record. The batch created points first_point_id .. +point_count-1.
CREATE TABLE point_requests (
  cell_id        TEXT   NOT NULL,
  session_id     BIGINT NOT NULL,
  request_id     TEXT   NOT NULL CHECK (request_id <> ''),
  first_point_id BIGINT NOT NULL,
  point_count    BIGINT NOT NULL CHECK (point_count >= 1),
  create_time    BIGINT NOT NULL,
  PRIMARY KEY (cell_id, session_id, request_id),
  FOREIGN KEY (cell_id, session_id) REFERENCES sessions (cell_id, id)
);

-- Excluding a point is a one-way state change: a row here, never an update.
CREATE TABLE point_exclusions (
  cell_id        TEXT   NOT NULL,
  session_id     BIGINT NOT NULL,
  point_id       BIGINT NOT NULL,
  reason         TEXT   NOT NULL,
  actor          TEXT   NOT NULL,
  exclusion_time BIGINT NOT NULL,
  PRIMARY KEY (cell_id, session_id, point_id),
  FOREIGN KEY (cell_id, session_id, point_id) REFERENCES points (cell_id, session_id, id)
);

-- b1_T_b2: p1 = R p2 + t; R row-major r11..r33, t in mm.
CREATE TABLE calibrations (
  cell_id          TEXT   NOT NULL REFERENCES cells (id),
  version          BIGINT NOT NULL CHECK (version >= 1),
  session_id       BIGINT,
  r11 DOUBLE PRECISION NOT NULL, r12 DOUBLE PRECISION NOT NULL, r13 DOUBLE PRECISION NOT NULL,
  r21 DOUBLE PRECISION NOT NULL, r22 DOUBLE PRECISION NOT NULL, r23 DOUBLE PRECISION NOT NULL,
  r31 DOUBLE PRECISION NOT NULL, r32 DOUBLE PRECISION NOT NULL, r33 DOUBLE PRECISION NOT NULL,
  tx  DOUBLE PRECISION NOT NULL, ty  DOUBLE PRECISION NOT NULL, tz  DOUBLE PRECISION NOT NULL,
  qw  DOUBLE PRECISION NOT NULL, qx  DOUBLE PRECISION NOT NULL,
  qy  DOUBLE PRECISION NOT NULL, qz  DOUBLE PRECISION NOT NULL,
  euler_z1_deg DOUBLE PRECISION NOT NULL, euler_y_deg DOUBLE PRECISION NOT NULL,
  euler_z2_deg DOUBLE PRECISION NOT NULL,
  model            TEXT   NOT NULL,
  estimator        TEXT   NOT NULL,
  options          TEXT CHECK (options IS NULL OR options::json IS NOT NULL),
  point_ids        TEXT   NOT NULL CHECK (point_ids::json IS NOT NULL),
  point_count      BIGINT NOT NULL CHECK (point_count >= 0),
  point_set_sha256 TEXT   NOT NULL CHECK (length(point_set_sha256) = 64),
  residuals        TEXT CHECK (residuals IS NULL OR residuals::json IS NOT NULL),
  uncertainty      TEXT CHECK (uncertainty IS NULL OR uncertainty::json IS NOT NULL),
  diagnostics      TEXT CHECK (diagnostics IS NULL OR diagnostics::json IS NOT NULL),
  solver_summary   TEXT   NOT NULL,
  author           TEXT   NOT NULL,
  create_time      BIGINT NOT NULL,
  label            TEXT   NOT NULL DEFAULT '',
  tool_offsets     TEXT CHECK (tool_offsets IS NULL OR tool_offsets::json IS NOT NULL),
  PRIMARY KEY (cell_id, version),
  FOREIGN KEY (cell_id, session_id) REFERENCES sessions (cell_id, id)
);

-- The append-only activation log. The active version of a cell is the
-- version of its highest seq; "active at T" is the latest event at or
-- before T.
CREATE TABLE activations (
  cell_id          TEXT   NOT NULL,
  seq              BIGINT NOT NULL CHECK (seq >= 1),
  version          BIGINT NOT NULL,
  activated_time   BIGINT NOT NULL,
  actor            TEXT   NOT NULL,
  reason           TEXT   NOT NULL,
  previous_version BIGINT,
  PRIMARY KEY (cell_id, seq),
  FOREIGN KEY (cell_id, version) REFERENCES calibrations (cell_id, version)
);

CREATE TABLE rejections (
  cell_id     TEXT   NOT NULL,
  version     BIGINT NOT NULL,
  reject_time BIGINT NOT NULL,
  actor       TEXT   NOT NULL,
  reason      TEXT   NOT NULL,
  PRIMARY KEY (cell_id, version),
  FOREIGN KEY (cell_id, version) REFERENCES calibrations (cell_id, version)
);

-- Every change; seq is one order for the whole database (gaps possible:
-- a rolled-back transaction consumes its number).
CREATE TABLE audit_events (
  seq        BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  cell_id    TEXT   NOT NULL,
  event_time BIGINT NOT NULL,
  actor      TEXT   NOT NULL,
  peer       TEXT   NOT NULL,
  action     TEXT   NOT NULL,
  resource   TEXT   NOT NULL,
  details    TEXT   NOT NULL CHECK (details::json IS NOT NULL)
);

CREATE TABLE request_log (
  cell_id        TEXT   NOT NULL REFERENCES cells (id),
  request_id     TEXT   NOT NULL CHECK (request_id <> '' AND length(request_id) <= 128),
  method         TEXT   NOT NULL
                   CHECK (method IN ('CreateSession', 'CloseSession', 'ExcludePoint',
                                     'SolveSession', 'ActivateCalibration',
                                     'RejectCalibration')),
  content_sha256 TEXT   NOT NULL CHECK (length(content_sha256) = 64),
  content_fields TEXT   NOT NULL CHECK (content_fields::json IS NOT NULL),
  resource       TEXT   NOT NULL,
  result_key     BIGINT NOT NULL CHECK (result_key >= 1),
  create_time    BIGINT NOT NULL,
  PRIMARY KEY (cell_id, request_id)
);

-- History ("newest first", time windows), "active at T" and the audit log
-- stay index lookups.
CREATE INDEX calibrations_by_time ON calibrations (cell_id, create_time, version);
CREATE INDEX activations_by_time ON activations (cell_id, activated_time, seq);
CREATE INDEX activations_by_version ON activations (cell_id, version);
CREATE INDEX audit_events_by_cell ON audit_events (cell_id, seq);

-- Refuses the statement: TG_ARGV[0] for UPDATE and TRUNCATE, TG_ARGV[1]
-- (when given) for DELETE.
CREATE FUNCTION handclasp_refuse() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
    MESSAGE = CASE WHEN TG_OP = 'DELETE' AND TG_NARGS > 1 THEN TG_ARGV[1]
                   ELSE TG_ARGV[0] END;
END $$;

CREATE FUNCTION handclasp_cells_fixed_identity() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  IF NEW.id IS DISTINCT FROM OLD.id OR NEW.create_time IS DISTINCT FROM OLD.create_time THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'a cell''s id and create_time never change';
  END IF;
  RETURN NEW;
END $$;

CREATE FUNCTION handclasp_sessions_update() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  IF (NEW.cell_id, NEW.id, NEW.mount1, NEW.mount2, NEW.tool1_x, NEW.tool1_y, NEW.tool1_z,
      NEW.tool2_x, NEW.tool2_y, NEW.tool2_z, NEW.opened_by, NEW.open_time)
     IS DISTINCT FROM
     (OLD.cell_id, OLD.id, OLD.mount1, OLD.mount2, OLD.tool1_x, OLD.tool1_y, OLD.tool1_z,
      OLD.tool2_x, OLD.tool2_y, OLD.tool2_z, OLD.opened_by, OLD.open_time) THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'a session''s recorded setup never changes';
  END IF;
  IF NEW.description IS DISTINCT FROM OLD.description THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'a session''s description never changes';
  END IF;
  IF (NEW.state, NEW.close_time, NEW.closed_by) IS DISTINCT FROM
     (OLD.state, OLD.close_time, OLD.closed_by)
     AND NOT (OLD.state = 1 AND NEW.state = 2) THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'a session can only go from OPEN to CLOSED, once';
  END IF;
  RETURN NEW;
END $$;

CREATE FUNCTION handclasp_calibrations_in_order() RETURNS trigger LANGUAGE plpgsql AS $$
DECLARE
  last_version BIGINT;
  last_time    BIGINT;
BEGIN
  SELECT version, create_time INTO last_version, last_time FROM calibrations
    WHERE cell_id = NEW.cell_id ORDER BY version DESC LIMIT 1;
  IF NEW.version <> coalesce(last_version, 0) + 1 THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'calibration versions are allocated 1, 2, 3 per cell';
  END IF;
  IF NEW.create_time < last_time THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'calibration create times never decrease per cell';
  END IF;
  RETURN NEW;
END $$;

CREATE FUNCTION handclasp_activations_in_order() RETURNS trigger LANGUAGE plpgsql AS $$
DECLARE
  last_seq     BIGINT;
  last_time    BIGINT;
  last_version BIGINT;
BEGIN
  -- The rejection first: the reason SQLite's triggers give for an event
  -- that breaks both rules.
  IF EXISTS (SELECT 1 FROM rejections WHERE cell_id = NEW.cell_id AND version = NEW.version) THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'a rejected calibration cannot be activated';
  END IF;
  SELECT seq, activated_time, version INTO last_seq, last_time, last_version
    FROM activations WHERE cell_id = NEW.cell_id ORDER BY seq DESC LIMIT 1;
  IF NEW.seq <> coalesce(last_seq, 0) + 1 OR NEW.activated_time < last_time
     OR NEW.previous_version IS DISTINCT FROM last_version THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'activation events are appended in seq and time order';
  END IF;
  RETURN NEW;
END $$;

CREATE FUNCTION handclasp_rejections_not_active() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  IF NEW.version IS NOT DISTINCT FROM (SELECT version FROM activations
                                       WHERE cell_id = NEW.cell_id
                                       ORDER BY seq DESC LIMIT 1) THEN
    RAISE EXCEPTION USING ERRCODE = 'integrity_constraint_violation',
      MESSAGE = 'the active calibration cannot be rejected';
  END IF;
  RETURN NEW;
END $$;

CREATE TRIGGER cells_no_delete BEFORE DELETE ON cells
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse('cells are never deleted');
CREATE TRIGGER cells_fixed_identity BEFORE UPDATE ON cells
  FOR EACH ROW EXECUTE FUNCTION handclasp_cells_fixed_identity();
CREATE TRIGGER sessions_no_delete BEFORE DELETE ON sessions
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse('sessions are never deleted');
CREATE TRIGGER sessions_update BEFORE UPDATE ON sessions
  FOR EACH ROW EXECUTE FUNCTION handclasp_sessions_update();

CREATE TRIGGER points_no_change BEFORE UPDATE OR DELETE ON points
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse(
    'points are immutable; exclude a point instead',
    'points are never deleted; exclude a point instead');
CREATE TRIGGER point_requests_no_change BEFORE UPDATE OR DELETE ON point_requests
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse('point requests are append-only');
CREATE TRIGGER point_exclusions_no_change BEFORE UPDATE OR DELETE ON point_exclusions
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse('point exclusions are append-only');
CREATE TRIGGER calibrations_no_change BEFORE UPDATE OR DELETE ON calibrations
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse(
    'calibrations are immutable; store a new version',
    'calibrations are immutable and never deleted');
CREATE TRIGGER calibrations_in_order BEFORE INSERT ON calibrations
  FOR EACH ROW EXECUTE FUNCTION handclasp_calibrations_in_order();
CREATE TRIGGER activations_no_change BEFORE UPDATE OR DELETE ON activations
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse('the activation log is append-only');
CREATE TRIGGER activations_in_order BEFORE INSERT ON activations
  FOR EACH ROW EXECUTE FUNCTION handclasp_activations_in_order();
CREATE TRIGGER rejections_no_change BEFORE UPDATE OR DELETE ON rejections
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse('the rejection log is append-only');
CREATE TRIGGER rejections_not_active BEFORE INSERT ON rejections
  FOR EACH ROW EXECUTE FUNCTION handclasp_rejections_not_active();
CREATE TRIGGER audit_events_no_change BEFORE UPDATE OR DELETE ON audit_events
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse('the audit log is append-only');
CREATE TRIGGER request_log_no_change BEFORE UPDATE OR DELETE ON request_log
  FOR EACH ROW EXECUTE FUNCTION handclasp_refuse('the request log is append-only');

-- TRUNCATE fires no row trigger: a statement trigger per table refuses it.
CREATE TRIGGER cells_no_truncate BEFORE TRUNCATE ON cells
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('cells are never deleted');
CREATE TRIGGER sessions_no_truncate BEFORE TRUNCATE ON sessions
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('sessions are never deleted');
CREATE TRIGGER points_no_truncate BEFORE TRUNCATE ON points
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('points are never deleted');
CREATE TRIGGER point_requests_no_truncate BEFORE TRUNCATE ON point_requests
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('point requests are append-only');
CREATE TRIGGER point_exclusions_no_truncate BEFORE TRUNCATE ON point_exclusions
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('point exclusions are append-only');
CREATE TRIGGER calibrations_no_truncate BEFORE TRUNCATE ON calibrations
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('calibrations are never deleted');
CREATE TRIGGER activations_no_truncate BEFORE TRUNCATE ON activations
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('the activation log is append-only');
CREATE TRIGGER rejections_no_truncate BEFORE TRUNCATE ON rejections
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('the rejection log is append-only');
CREATE TRIGGER audit_events_no_truncate BEFORE TRUNCATE ON audit_events
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('the audit log is append-only');
CREATE TRIGGER request_log_no_truncate BEFORE TRUNCATE ON request_log
  FOR EACH STATEMENT EXECUTE FUNCTION handclasp_refuse('the request log is append-only');

INSERT INTO handclasp_schema (application, version) VALUES ('handclasp', 1);
)sql";

// Schema 2: AddPoints as one function, so that a call is one statement run
// in autocommit (one round trip, COMMIT included) instead of BEGIN, six
// statements and COMMIT. It does what the C++ side did, in the same order
// and under the same cell row lock: lock the cell, read the session, look up
// the request_id, check the session is open and has room, then insert the
// points, the point_requests row and the audit event. The point count is
// max(id) (ids are gapless 1..n per session, and points are never deleted):
// O(log n) on the primary key, where count(*) read every point. The store
// builds every message from the outcome (db/store_contract.cc):
//   1 no such cell, 2 no such session, 3 the request_id was seen (o_first,
//   o_count: that batch), 4 the session is closed, 5 the session is full
//   (o_count: its points), 0 written (o_first: the first new id).
// The audit details are p_details_head || o_first || p_details_tail.
constexpr const char* kPgMigration2 = R"sql(
CREATE FUNCTION handclasp_add_points(
    p_cell TEXT, p_session BIGINT, p_request TEXT, p_max_points BIGINT,
    p_p1x DOUBLE PRECISION[], p_p1y DOUBLE PRECISION[], p_p1z DOUBLE PRECISION[],
    p_p2x DOUBLE PRECISION[], p_p2y DOUBLE PRECISION[], p_p2z DOUBLE PRECISION[],
    p_raw1 TEXT[], p_raw2 TEXT[], p_actor TEXT, p_source TEXT, p_now BIGINT, p_peer TEXT,
    p_resource TEXT, p_details_head TEXT, p_details_tail TEXT,
    OUT o_outcome INT, OUT o_first BIGINT, OUT o_count BIGINT)
LANGUAGE plpgsql AS $$
DECLARE
  v_state BIGINT;
  v_n BIGINT := cardinality(p_p1x);
BEGIN
  PERFORM 1 FROM cells c WHERE c.id = p_cell FOR UPDATE;
  IF NOT FOUND THEN
    o_outcome := 1;
    RETURN;
  END IF;
  SELECT s.state INTO v_state FROM sessions s WHERE s.cell_id = p_cell AND s.id = p_session;
  IF NOT FOUND THEN
    o_outcome := 2;
    RETURN;
  END IF;
  IF p_request <> '' THEN
    SELECT r.first_point_id, r.point_count INTO o_first, o_count FROM point_requests r
      WHERE r.cell_id = p_cell AND r.session_id = p_session AND r.request_id = p_request;
    IF FOUND THEN
      o_outcome := 3;
      RETURN;
    END IF;
  END IF;
  IF v_state = 2 THEN
    o_outcome := 4;
    RETURN;
  END IF;
  SELECT coalesce(max(p.id), 0) INTO o_count FROM points p
    WHERE p.cell_id = p_cell AND p.session_id = p_session;
  IF o_count + v_n > p_max_points THEN
    o_outcome := 5;
    RETURN;
  END IF;
  o_first := o_count + 1;
  INSERT INTO points (cell_id, session_id, id, p1_x, p1_y, p1_z, p2_x, p2_y, p2_z, raw_pose1,
                      raw_pose2, request_id, actor, source, create_time)
    SELECT p_cell, p_session, o_first + t.k - 1, t.p1x, t.p1y, t.p1z, t.p2x, t.p2y, t.p2z,
           t.r1, t.r2, p_request, p_actor, p_source, p_now
    FROM unnest(p_p1x, p_p1y, p_p1z, p_p2x, p_p2y, p_p2z, p_raw1, p_raw2) WITH ORDINALITY
      AS t(p1x, p1y, p1z, p2x, p2y, p2z, r1, r2, k);
  IF p_request <> '' THEN
    INSERT INTO point_requests (cell_id, session_id, request_id, first_point_id, point_count,
                                create_time)
      VALUES (p_cell, p_session, p_request, o_first, v_n, p_now);
  END IF;
  INSERT INTO audit_events (cell_id, event_time, actor, peer, action, resource, details)
    VALUES (p_cell, p_now, p_actor, p_peer, 'AddPoints', p_resource,
            p_details_head || o_first::text || p_details_tail);
  o_count := v_n;
  o_outcome := 0;
END
$$;
)sql";

constexpr const char* kPgMigrations[] = {kPgMigration1, kPgMigration2};
static_assert(sizeof(kPgMigrations) / sizeof(kPgMigrations[0]) == kLatestPgSchemaVersion);

// What the database holds now: nullopt = no handclasp_schema table.
struct SchemaState {
  bool has_table = false;
  int64_t version = 0;
  bool marked = false;  // the one row says application 'handclasp'
};

SchemaState ReadState(pqxx::dbtransaction& tx) {
  SchemaState state;
  const pqxx::result exists = tx.exec("SELECT to_regclass('handclasp_schema') IS NOT NULL");
  state.has_table = exists[0][0].as<bool>();
  if (!state.has_table) return state;
  const pqxx::result rows = tx.exec("SELECT application, version FROM handclasp_schema");
  if (rows.size() == 1 && PgText(rows[0][0]) == "handclasp") {
    state.marked = true;
    state.version = PgInt64(rows[0][1]);
  }
  return state;
}

Status CheckCompatible(const SchemaState& state) {
  if (state.has_table && !state.marked) {
    return FailedPreconditionError(
        "the database is not a handclasp database (its handclasp_schema table does not name "
        "handclasp)");
  }
  if (state.version > kLatestPgSchemaVersion) {
    return FailedPreconditionError("database schema version " + std::to_string(state.version) +
                                   " is newer than this handclaspd (supports up to " +
                                   std::to_string(kLatestPgSchemaVersion) +
                                   "); upgrade handclaspd");
  }
  return OkStatus();
}

}  // namespace

StatusOr<int64_t> PgSchemaVersion(pqxx::connection& c) {
  try {
    pqxx::read_transaction tx(c);
    const SchemaState state = ReadState(tx);
    tx.commit();
    return state.version;
  } catch (const std::exception& e) {
    return PgError(e, "reading the schema version", false);
  }
}

Status PgMigrate(pqxx::connection& c, int target) {
  if (target < 0 || target > kLatestPgSchemaVersion) {
    return InternalError("no schema version " + std::to_string(target));
  }
  while (true) {
    std::string step = "schema check";
    try {
      pqxx::work tx(c);
      // Held to the end of the transaction: a second server starting now
      // waits here, then reads the version this one committed.
      tx.exec("SELECT pg_advisory_xact_lock(" + std::to_string(kPgMigrationLockKey) + ")");
      const SchemaState state = ReadState(tx);
      Status compatible = CheckCompatible(state);
      if (!compatible.ok()) return compatible;  // ~work rolls back; nothing was written
      if (state.version >= target) return OkStatus();
      const int64_t to = state.version + 1;
      step = "migration " + std::to_string(to);
      if (to == 1) {
        const pqxx::result objects = tx.exec(
            "SELECT count(*) FROM pg_class c JOIN pg_namespace n ON n.oid = c.relnamespace "
            "WHERE n.nspname = current_schema() AND c.relkind IN ('r', 'p', 'v', 'm', 'S', 'f')");
        if (PgInt64(objects[0][0]) != 0) {
          return FailedPreconditionError(
              "the database is not a handclasp database (it has tables but no handclasp "
              "schema version)");
        }
      }
      tx.exec(kPgMigrations[to - 1]);
      if (to > 1) tx.exec("UPDATE handclasp_schema SET version = " + std::to_string(to));
      step += ": commit";
      tx.commit();
    } catch (const std::exception& e) {
      return PgError(e, step, step.find("commit") != std::string::npos);
    }
  }
}

}  // namespace handclasp::db::internal
