#include "db/sqlite_rows.h"

#include "core/resource_names.h"
#include "db/sqlite_queries.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {

// --- row readers -------------------------------------------------------------

Cell ReadCell(internal::Statement& st) {
  Cell cell;
  cell.id = st.Text(0);
  cell.display_name = st.Text(1);
  cell.description = st.Text(2);
  Robot* robots[] = {&cell.robot1, &cell.robot2};
  for (int r = 0; r < 2; ++r) {
    const int base = 3 + 6 * r;
    robots[r]->name = st.Text(base);
    robots[r]->model = st.Text(base + 1);
    robots[r]->mount = st.Text(base + 2);
    for (int k = 0; k < 3; ++k) {
      robots[r]->tool_offset_mm[k] = st.Double(base + 3 + k);
    }
  }
  cell.created_by = st.Text(15);
  cell.create_time_us = st.Int64(16);
  return cell;
}

Session ReadSession(internal::Statement& st) {
  Session s;
  s.cell_id = st.Text(0);
  s.id = st.Int64(1);
  s.state = st.Int64(2) == 2 ? SessionState::kClosed : SessionState::kOpen;
  s.description = st.Text(3);
  s.mount1 = st.Text(4);
  s.mount2 = st.Text(5);
  for (int k = 0; k < 3; ++k) {
    s.tool_offset1_mm[k] = st.Double(6 + k);
    s.tool_offset2_mm[k] = st.Double(9 + k);
  }
  s.opened_by = st.Text(12);
  s.open_time_us = st.Int64(13);
  s.close_time_us = st.OptionalInt64(14);
  s.closed_by = st.Text(15);
  s.point_count = st.Int64(16);
  s.excluded_count = st.Int64(17);
  return s;
}

Point ReadPoint(internal::Statement& st) {
  Point p;
  p.cell_id = st.Text(0);
  p.session_id = st.Int64(1);
  p.id = st.Int64(2);
  for (int k = 0; k < 3; ++k) {
    p.p1_mm[k] = st.Double(3 + k);
    p.p2_mm[k] = st.Double(6 + k);
  }
  p.raw_pose1_json = st.Text(9);
  p.raw_pose2_json = st.Text(10);
  p.create_time_us = st.Int64(11);
  p.request_id = st.Text(12);
  p.actor = st.Text(13);
  p.source = st.Text(14);
  p.excluded = st.Int64(15) != 0;
  if (p.excluded) {
    p.exclusion_reason = st.Text(16);
    p.excluded_by = st.Text(17);
    p.exclusion_time_us = st.Int64(18);
  }
  return p;
}

StatusOr<Calibration> ReadCalibration(internal::Statement& st) {
  Calibration c;
  c.cell_id = st.Text(0);
  c.version = st.Int64(1);
  c.session_id = st.OptionalInt64(2);
  for (int k = 0; k < 9; ++k) c.b1_R_b2[k] = st.Double(3 + k);
  for (int k = 0; k < 3; ++k) c.b1_t_b2_mm[k] = st.Double(12 + k);
  for (int k = 0; k < 4; ++k) c.quaternion_wxyz[k] = st.Double(15 + k);
  for (int k = 0; k < 3; ++k) c.euler_zyz_deg[k] = st.Double(19 + k);
  c.model = st.Text(22);
  c.estimator = st.Text(23);
  c.options_json = st.Text(24);
  StatusOr<std::vector<int64_t>> ids = ParsePointIds(st.Text(25));
  if (!ids.ok()) {
    return ids.status().Annotated(CalibrationName(c.cell_id, c.version));
  }
  c.point_ids = std::move(*ids);
  c.point_set_sha256 = st.Text(26);
  c.residuals_json = st.Text(27);
  c.uncertainty_json = st.Text(28);
  c.diagnostics_json = st.Text(29);
  c.solver_summary = st.Text(30);
  c.label = st.Text(31);
  c.author = st.Text(32);
  c.create_time_us = st.Int64(33);
  c.tool_offsets_json = st.Text(38);
  c.state = CalibrationStateFromCode(st.Int64(37));
  if (c.state == CalibrationState::kRejected) {
    Rejection r;
    r.cell_id = c.cell_id;
    r.version = c.version;
    r.reject_time_us = st.Int64(34);
    r.actor = st.Text(35);
    r.reason = st.Text(36);
    c.rejection = std::move(r);
  }
  return c;
}

ActivationEvent ReadActivation(internal::Statement& st) {
  ActivationEvent e;
  e.cell_id = st.Text(0);
  e.seq = st.Int64(1);
  e.version = st.Int64(2);
  e.activated_time_us = st.Int64(3);
  e.actor = st.Text(4);
  e.reason = st.Text(5);
  e.previous_version = st.OptionalInt64(6);
  return e;
}

// --- queries shared by several methods (run inside a transaction) ----------

StatusOr<bool> CellExists(Connection& c, const std::string& cell) {
  StatusOr<StatementRef> st = c.Prepare("SELECT 1 FROM cells WHERE id = ?1");
  if (!st.ok()) return st.status();
  Status bound = (*st)->BindAll(cell);
  if (!bound.ok()) return bound;
  return (*st)->Step();
}

Status RequireCell(Connection& c, const std::string& cell) {
  StatusOr<bool> exists = CellExists(c, cell);
  if (!exists.ok()) return exists.status();
  if (!*exists) return NotFound(CellName(cell));
  return OkStatus();
}

StatusOr<Cell> SelectCell(Connection& c, const std::string& cell) {
  StatusOr<StatementRef> st = c.Prepare("SELECT " HC_CELL_COLUMNS " FROM cells WHERE id = ?1");
  if (!st.ok()) return st.status();
  Status bound = (*st)->BindAll(cell);
  if (!bound.ok()) return bound;
  StatusOr<bool> row = (*st)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return NotFound(CellName(cell));
  Cell result = ReadCell(**st);
  Status columns = (*st)->CheckColumns();
  if (!columns.ok()) return columns;
  return result;
}

// kNotFound names the cell when it is the cell that is missing.
StatusOr<Session> SelectSession(Connection& c, const std::string& cell, int64_t session) {
  {
    StatusOr<StatementRef> st = c.Prepare(kSelectSessionSql);
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell, session);
    if (!bound.ok()) return bound;
    StatusOr<bool> row = (*st)->Step();
    if (!row.ok()) return row.status();
    if (*row) {
      Session result = ReadSession(**st);
      Status columns = (*st)->CheckColumns();
      if (!columns.ok()) return columns;
      return result;
    }
  }
  Status cell_exists = RequireCell(c, cell);
  if (!cell_exists.ok()) return cell_exists;
  return NotFound(SessionName(cell, session));
}

StatusOr<Point> SelectPoint(Connection& c, const std::string& cell, int64_t session,
                            int64_t point) {
  {
    StatusOr<StatementRef> st =
        c.Prepare(HC_POINT_SELECT "WHERE p.cell_id = ?1 AND p.session_id = ?2 AND p.id = ?3");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell, session, point);
    if (!bound.ok()) return bound;
    StatusOr<bool> row = (*st)->Step();
    if (!row.ok()) return row.status();
    if (*row) {
      Point result = ReadPoint(**st);
      Status columns = (*st)->CheckColumns();
      if (!columns.ok()) return columns;
      return result;
    }
  }
  StatusOr<Session> s = SelectSession(c, cell, session);
  if (!s.ok()) return s.status();
  return NotFound(PointName(cell, session, point));
}

// The cell's latest activation event, or nullopt.
StatusOr<std::optional<ActivationEvent>> LatestActivation(Connection& c, const std::string& cell) {
  StatusOr<StatementRef> st = c.Prepare(internal::kLatestActivationSql);
  if (!st.ok()) return st.status();
  Status bound = (*st)->BindAll(cell);
  if (!bound.ok()) return bound;
  StatusOr<bool> row = (*st)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return std::optional<ActivationEvent>();
  ActivationEvent e = ReadActivation(**st);
  Status columns = (*st)->CheckColumns();
  if (!columns.ok()) return columns;
  return std::optional<ActivationEvent>(std::move(e));
}

StatusOr<ActivationEvent> SelectActivation(Connection& c, const std::string& cell, int64_t seq) {
  StatusOr<StatementRef> st = c.Prepare("SELECT " HC_ACTIVATION_COLUMNS
                                        " FROM activations WHERE cell_id = ?1 AND seq = ?2");
  if (!st.ok()) return st.status();
  Status bound = (*st)->BindAll(cell, seq);
  if (!bound.ok()) return bound;
  StatusOr<bool> row = (*st)->Step();
  if (!row.ok()) return row.status();
  if (!*row) {
    return ActivationNotFoundError(cell, seq);
  }
  ActivationEvent e = ReadActivation(**st);
  Status columns = (*st)->CheckColumns();
  if (!columns.ok()) return columns;
  return e;
}

StatusOr<std::optional<int64_t>> ActiveVersion(Connection& c, const std::string& cell) {
  StatusOr<std::optional<ActivationEvent>> latest = LatestActivation(c, cell);
  if (!latest.ok()) return latest.status();
  if (!latest->has_value()) return std::optional<int64_t>();
  return std::optional<int64_t>((*latest)->version);
}

StatusOr<Calibration> SelectCalibration(Connection& c, const std::string& cell, int64_t version) {
  StatusOr<std::optional<int64_t>> active = ActiveVersion(c, cell);
  if (!active.ok()) return active.status();
  {
    StatusOr<StatementRef> st = c.Prepare(internal::kSelectCalibrationSql);
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell, *active, 1, version);
    if (!bound.ok()) return bound;
    StatusOr<bool> row = (*st)->Step();
    if (!row.ok()) return row.status();
    if (*row) {
      StatusOr<Calibration> result = ReadCalibration(**st);
      Status columns = (*st)->CheckColumns();
      if (!columns.ok()) return columns;
      return result;
    }
  }
  Status cell_exists = RequireCell(c, cell);
  if (!cell_exists.ok()) return cell_exists;
  return NotFound(CalibrationName(cell, version));
}

// Validates a JSON text with SQLite's own parser (what the CHECK
// constraints use), so a bad value gets a message naming the field.
Status CheckJson(Connection& c, const std::string& text, const std::string& field) {
  if (text.empty()) return OkStatus();
  StatusOr<StatementRef> st = c.Prepare("SELECT json_valid(?1)");
  if (!st.ok()) return st.status();
  Status bound = (*st)->BindAll(text);
  if (!bound.ok()) return bound;
  StatusOr<bool> row = (*st)->Step();
  if (!row.ok()) return row.status();
  if (!*row || (*st)->Int64(0) != 1) {
    return InvalidArgumentError(field + " is not valid JSON");
  }
  return OkStatus();
}

}  // namespace handclasp::db::internal
