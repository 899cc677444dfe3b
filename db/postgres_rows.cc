#include "db/postgres_rows.h"

#include <map>

#include "core/resource_names.h"

namespace handclasp::db::internal {
namespace {

constexpr PgQuery kLockCell{"lock_cell",
                            "SELECT " HC_PG_CELL_COLUMNS " FROM cells WHERE id = $1 FOR UPDATE"};
constexpr PgQuery kSelectCell{"select_cell",
                              "SELECT " HC_PG_CELL_COLUMNS " FROM cells WHERE id = $1"};
constexpr PgQuery kCellExists{"cell_exists", "SELECT 1 FROM cells WHERE id = $1"};
constexpr PgQuery kSelectSession{"select_session",
                                 HC_PG_SESSION_SELECT "WHERE s.cell_id = $1 AND s.id = $2"};
constexpr PgQuery kSelectPoint{
    "select_point", HC_PG_POINT_SELECT "WHERE p.cell_id = $1 AND p.session_id = $2 AND p.id = $3"};
constexpr PgQuery kLatestActivation{
    "latest_activation", "SELECT " HC_PG_ACTIVATION_COLUMNS
                         " FROM activations WHERE cell_id = $1 ORDER BY seq DESC LIMIT 1"};
constexpr PgQuery kSelectActivation{"select_activation",
                                    "SELECT " HC_PG_ACTIVATION_COLUMNS
                                    " FROM activations WHERE cell_id = $1 AND seq = $2"};
// $1 cell, $2 version; the active version in the same statement.
constexpr PgQuery kSelectCalibration{
    "select_calibration",
    HC_PG_CALIBRATION_SELECT_FOR(HC_PG_ACTIVE_VERSION_OF_CELL,
                                 "true") "WHERE c.cell_id = $1 AND c.version = $2"};
// $1 cell: the calibration of the latest activation, then that activation's
// columns (kActivationColumns of them), in one statement.
constexpr PgQuery kSelectActiveCalibration{
    "select_active_calibration",
    "WITH la AS (SELECT " HC_PG_ACTIVATION_COLUMNS
    " FROM activations WHERE cell_id = $1 ORDER BY seq DESC LIMIT 1) "
    "SELECT q.*, la.* FROM la JOIN (" HC_PG_CALIBRATION_SELECT_FOR(
        "(SELECT version FROM la)", "true") "WHERE c.cell_id = $1) q ON q.version = la.version"};
constexpr pqxx::row::size_type kActivationColumns = 7;
constexpr PgQuery kFindRequest{"find_request",
                               "SELECT method, content_sha256, resource, result_key, create_time "
                               "FROM request_log WHERE cell_id = $1 AND request_id = $2"};
constexpr PgQuery kRequestFields{
    "request_fields",
    "SELECT j.key, j.value FROM request_log r, json_each_text(r.content_fields::json) j "
    "WHERE r.cell_id = $1 AND r.request_id = $2"};
constexpr PgQuery kLogRequest{
    "log_request",
    "INSERT INTO request_log (cell_id, request_id, method, content_sha256, content_fields, "
    "resource, result_key, create_time) VALUES ($1, $2, $3, $4, $5, $6, $7, $8)"};
constexpr PgQuery kAppendAudit{
    "append_audit",
    "INSERT INTO audit_events (cell_id, event_time, actor, peer, action, resource, details) "
    "VALUES ($1, $2, $3, $4, $5, $6, $7)"};

}  // namespace

// --- row readers (column order as in the SQLite engine's) ---------------------

Cell PgReadCell(const pqxx::row& row) {
  Cell cell;
  cell.id = PgText(row[0]);
  cell.display_name = PgText(row[1]);
  cell.description = PgText(row[2]);
  Robot* robots[] = {&cell.robot1, &cell.robot2};
  for (int r = 0; r < 2; ++r) {
    const int base = 3 + 6 * r;
    robots[r]->name = PgText(row[base]);
    robots[r]->model = PgText(row[base + 1]);
    robots[r]->mount = PgText(row[base + 2]);
    for (int k = 0; k < 3; ++k) robots[r]->tool_offset_mm[k] = PgDouble(row[base + 3 + k]);
  }
  cell.created_by = PgText(row[15]);
  cell.create_time_us = PgInt64(row[16]);
  return cell;
}

Session PgReadSession(const pqxx::row& row) {
  Session s;
  s.cell_id = PgText(row[0]);
  s.id = PgInt64(row[1]);
  s.state = PgInt64(row[2]) == 2 ? SessionState::kClosed : SessionState::kOpen;
  s.description = PgText(row[3]);
  s.mount1 = PgText(row[4]);
  s.mount2 = PgText(row[5]);
  for (int k = 0; k < 3; ++k) {
    s.tool_offset1_mm[k] = PgDouble(row[6 + k]);
    s.tool_offset2_mm[k] = PgDouble(row[9 + k]);
  }
  s.opened_by = PgText(row[12]);
  s.open_time_us = PgInt64(row[13]);
  s.close_time_us = PgOptionalInt64(row[14]);
  s.closed_by = PgText(row[15]);
  s.point_count = PgInt64(row[16]);
  s.excluded_count = PgInt64(row[17]);
  return s;
}

Point PgReadPoint(const pqxx::row& row) {
  Point p;
  p.cell_id = PgText(row[0]);
  p.session_id = PgInt64(row[1]);
  p.id = PgInt64(row[2]);
  for (int k = 0; k < 3; ++k) {
    p.p1_mm[k] = PgDouble(row[3 + k]);
    p.p2_mm[k] = PgDouble(row[6 + k]);
  }
  p.raw_pose1_json = PgText(row[9]);
  p.raw_pose2_json = PgText(row[10]);
  p.create_time_us = PgInt64(row[11]);
  p.request_id = PgText(row[12]);
  p.actor = PgText(row[13]);
  p.source = PgText(row[14]);
  p.excluded = PgInt64(row[15]) != 0;
  if (p.excluded) {
    p.exclusion_reason = PgText(row[16]);
    p.excluded_by = PgText(row[17]);
    p.exclusion_time_us = PgInt64(row[18]);
  }
  return p;
}

StatusOr<Calibration> PgReadCalibration(const pqxx::row& row) {
  Calibration c;
  c.cell_id = PgText(row[0]);
  c.version = PgInt64(row[1]);
  c.session_id = PgOptionalInt64(row[2]);
  for (int k = 0; k < 9; ++k) c.b1_R_b2[k] = PgDouble(row[3 + k]);
  for (int k = 0; k < 3; ++k) c.b1_t_b2_mm[k] = PgDouble(row[12 + k]);
  for (int k = 0; k < 4; ++k) c.quaternion_wxyz[k] = PgDouble(row[15 + k]);
  for (int k = 0; k < 3; ++k) c.euler_zyz_deg[k] = PgDouble(row[19 + k]);
  c.model = PgText(row[22]);
  c.estimator = PgText(row[23]);
  c.options_json = PgText(row[24]);
  StatusOr<std::vector<int64_t>> ids = ParsePointIds(PgText(row[25]));
  if (!ids.ok()) return ids.status().Annotated(CalibrationName(c.cell_id, c.version));
  c.point_ids = std::move(*ids);
  c.point_set_sha256 = PgText(row[26]);
  c.residuals_json = PgText(row[27]);
  c.uncertainty_json = PgText(row[28]);
  c.diagnostics_json = PgText(row[29]);
  c.solver_summary = PgText(row[30]);
  c.label = PgText(row[31]);
  c.author = PgText(row[32]);
  c.create_time_us = PgInt64(row[33]);
  c.tool_offsets_json = PgText(row[38]);
  c.state = CalibrationStateFromCode(PgInt64(row[37]));
  if (c.state == CalibrationState::kRejected) {
    c.rejection =
        Rejection{c.cell_id, c.version, PgInt64(row[34]), PgText(row[35]), PgText(row[36])};
  }
  return c;
}

ActivationEvent PgReadActivation(const pqxx::row& row) {
  ActivationEvent e;
  e.cell_id = PgText(row[0]);
  e.seq = PgInt64(row[1]);
  e.version = PgInt64(row[2]);
  e.activated_time_us = PgInt64(row[3]);
  e.actor = PgText(row[4]);
  e.reason = PgText(row[5]);
  e.previous_version = PgOptionalInt64(row[6]);
  return e;
}

// --- shared queries ----------------------------------------------------------

StatusOr<Cell> PgLockCell(PgTx& tx, const std::string& cell) {
  const pqxx::result r = tx.Exec(kLockCell, cell);
  if (r.empty()) return NotFound(CellName(cell));
  return PgReadCell(r[0]);
}

StatusOr<Cell> PgSelectCell(PgTx& tx, const std::string& cell) {
  const pqxx::result r = tx.Exec(kSelectCell, cell);
  if (r.empty()) return NotFound(CellName(cell));
  return PgReadCell(r[0]);
}

Status PgRequireCell(PgTx& tx, const std::string& cell) {
  if (tx.Exec(kCellExists, cell).empty()) return NotFound(CellName(cell));
  return OkStatus();
}

StatusOr<Session> PgSelectSession(PgTx& tx, const std::string& cell, int64_t session) {
  const pqxx::result r = tx.Exec(kSelectSession, cell, session);
  if (!r.empty()) return PgReadSession(r[0]);
  Status cell_exists = PgRequireCell(tx, cell);
  if (!cell_exists.ok()) return cell_exists;
  return NotFound(SessionName(cell, session));
}

StatusOr<Point> PgSelectPoint(PgTx& tx, const std::string& cell, int64_t session, int64_t point) {
  const pqxx::result r = tx.Exec(kSelectPoint, cell, session, point);
  if (!r.empty()) return PgReadPoint(r[0]);
  StatusOr<Session> s = PgSelectSession(tx, cell, session);
  if (!s.ok()) return s.status();
  return NotFound(PointName(cell, session, point));
}

StatusOr<std::optional<ActivationEvent>> PgLatestActivation(PgTx& tx, const std::string& cell) {
  const pqxx::result r = tx.Exec(kLatestActivation, cell);
  if (r.empty()) return std::optional<ActivationEvent>();
  return std::optional<ActivationEvent>(PgReadActivation(r[0]));
}

StatusOr<ActivationEvent> PgSelectActivation(PgTx& tx, const std::string& cell, int64_t seq) {
  const pqxx::result r = tx.Exec(kSelectActivation, cell, seq);
  if (r.empty()) return ActivationNotFoundError(cell, seq);
  return PgReadActivation(r[0]);
}

StatusOr<Calibration> PgSelectCalibration(PgTx& tx, const std::string& cell, int64_t version) {
  const pqxx::result r = tx.Exec(kSelectCalibration, cell, version);
  if (!r.empty()) return PgReadCalibration(r[0]);
  Status cell_exists = PgRequireCell(tx, cell);
  if (!cell_exists.ok()) return cell_exists;
  return NotFound(CalibrationName(cell, version));
}

StatusOr<std::optional<ActiveCalibration>> PgSelectActiveCalibration(PgTx& tx,
                                                                     const std::string& cell) {
  const pqxx::result r = tx.Exec(kSelectActiveCalibration, cell);
  if (r.empty()) return std::optional<ActiveCalibration>();
  const pqxx::row& row = r[0];
  const pqxx::row::size_type split = row.size() - kActivationColumns;
  StatusOr<Calibration> calibration = PgReadCalibration(row.slice(0, split));
  if (!calibration.ok()) return calibration.status();
  return std::optional<ActiveCalibration>(
      ActiveCalibration{std::move(*calibration), PgReadActivation(row.slice(split, row.size()))});
}

StatusOr<std::optional<LoggedRequest>> PgFindLoggedRequest(PgTx& tx, const std::string& cell_id,
                                                           RequestMethod method,
                                                           const RequestKey& key) {
  if (key.request_id.empty()) return std::optional<LoggedRequest>();
  const pqxx::result r = tx.Exec(kFindRequest, cell_id, key.request_id);
  if (r.empty()) return std::optional<LoggedRequest>();
  StatusOr<RequestMethod> parsed = ParseRequestMethod(PgText(r[0][0]));
  if (!parsed.ok()) return parsed.status();
  LoggedRequest logged;
  logged.cell_id = cell_id;
  logged.request_id = key.request_id;
  logged.method = *parsed;
  logged.content_sha256 = PgText(r[0][1]);
  logged.resource = PgText(r[0][2]);
  logged.result_key = PgInt64(r[0][3]);
  logged.create_time_us = PgInt64(r[0][4]);
  Status replay = CheckReplay(
      cell_id, method, key, logged, [&]() -> StatusOr<std::map<std::string, std::string>> {
        std::map<std::string, std::string> fields;
        for (const pqxx::row& row : tx.Exec(kRequestFields, cell_id, key.request_id)) {
          fields[PgText(row[0])] = PgText(row[1]);
        }
        return fields;
      });
  if (!replay.ok()) return replay;
  return std::optional<LoggedRequest>(std::move(logged));
}

void PgLogRequest(PgTx& tx, const std::string& cell_id, RequestMethod method, const RequestKey& key,
                  const std::string& resource, int64_t result_key, int64_t time_us) {
  if (key.request_id.empty()) return;
  tx.Exec(kLogRequest, cell_id, key.request_id, RequestMethodName(method), key.content_sha256,
          FieldDigestsJson(key), resource, result_key, time_us);
}

void PgAppendAudit(PgTx& tx, const AuditRecord& record) {
  tx.Exec(kAppendAudit, std::string(record.cell_id), record.time_us, std::string(record.actor),
          std::string(record.peer), record.action, record.resource, record.details_json);
}

}  // namespace handclasp::db::internal
