// The SQLite engine behind db::Store.
//
// Connections: one writer connection, guarded by a mutex (SQLite has one
// writer at a time anyway; the mutex keeps this process's writers from
// spinning on the busy handler), and a pool of reader connections (WAL lets
// them read beside the writer). A connection is leased to one thread for a
// whole transaction, so statements are never shared across threads; each
// connection caches its prepared statements.
#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <limits>
#include <mutex>
#include <string>
#include <type_traits>
#include <unordered_set>
#include <utility>
#include <vector>

#include "db/audit.h"
#include "db/migrations.h"
#include "db/sqlite_connection.h"
#include "db/sqlite_queries.h"
#include "db/store.h"
#include "core/resource_names.h"

namespace handclasp::db {
namespace {

using internal::AuditRecord;
using internal::Connection;
using internal::JsonObject;
using internal::ConnectionOptions;
using internal::StatementRef;
using internal::TextOrNull;
using internal::Transaction;

constexpr int64_t kMaxInt64 = std::numeric_limits<int64_t>::max();
constexpr size_t kMaxRequestIdLength = 128;
constexpr int kDefaultActivationLimit = 1000;

int64_t SystemClockUs() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// --- names and validation --------------------------------------------------

Status NotFound(const std::string& name) { return NotFoundError(name + " does not exist"); }

Status CheckCellId(const std::string& id) {
  if (IsValidCellId(id)) return OkStatus();
  return InvalidArgumentError("invalid cell id '" + id +
                         "': use 1-63 characters a-z, 0-9 and '-', starting "
                         "with a letter and not ending with '-'");
}

template <size_t N>
Status CheckFinite(const std::array<double, N>& values,
                   const std::string& what) {
  for (size_t i = 0; i < N; ++i) {
    if (!std::isfinite(values[i])) {
      return InvalidArgumentError(what + "[" + std::to_string(i) +
                             "] is not a finite number");
    }
  }
  return OkStatus();
}

bool IsLowerHex64(const std::string& s) {
  return s.size() == 64 && std::all_of(s.begin(), s.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

StatusOr<int> EffectivePageSize(int page_size) {
  if (page_size < 0) {
    return InvalidArgumentError("page_size must not be negative");
  }
  if (page_size == 0) return kDefaultPageSize;
  return std::min(page_size, kMaxPageSize);
}

// --- page tokens: hex("<list kind>|<filter fingerprint>|<cursor>") ----------

std::string HexEncode(const std::string& raw) {
  static const char kDigits[] = "0123456789abcdef";
  std::string out;
  out.reserve(raw.size() * 2);
  for (unsigned char c : raw) {
    out.push_back(kDigits[c >> 4]);
    out.push_back(kDigits[c & 15]);
  }
  return out;
}

bool HexDecode(const std::string& hex, std::string* raw) {
  if (hex.size() % 2 != 0) return false;
  auto value = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
  };
  raw->clear();
  for (size_t i = 0; i < hex.size(); i += 2) {
    const int hi = value(hex[i]);
    const int lo = value(hex[i + 1]);
    if (hi < 0 || lo < 0) return false;
    raw->push_back(static_cast<char>(hi * 16 + lo));
  }
  return true;
}

std::string MakePageToken(const std::string& fingerprint,
                          const std::string& cursor) {
  return HexEncode(fingerprint + "|" + cursor);
}

// The cursor of a token made for the same fingerprint; kInvalidArgument
// otherwise.
StatusOr<std::string> ParsePageToken(const std::string& token,
                                   const std::string& fingerprint) {
  std::string raw;
  const std::string prefix = fingerprint + "|";
  if (!HexDecode(token, &raw) || raw.compare(0, prefix.size(), prefix) != 0) {
    return InvalidArgumentError(
        "invalid page_token: it must come from the previous response of the "
        "same list call with the same filter");
  }
  return raw.substr(prefix.size());
}

StatusOr<int64_t> ParseIntCursor(const std::string& token,
                               const std::string& fingerprint) {
  StatusOr<std::string> cursor = ParsePageToken(token, fingerprint);
  if (!cursor.ok()) return cursor.status();
  try {
    size_t used = 0;
    const long long value = std::stoll(*cursor, &used);
    if (used == cursor->size()) return static_cast<int64_t>(value);
  } catch (const std::exception&) {
  }
  return InvalidArgumentError("invalid page_token");
}

std::string PointIdsJson(const std::vector<int64_t>& ids) {
  std::string out = "[";
  for (size_t i = 0; i < ids.size(); ++i) {
    if (i > 0) out += ",";
    out += std::to_string(ids[i]);
  }
  out += "]";
  return out;
}

// Parses the "[1,2,3]" this file writes.
StatusOr<std::vector<int64_t>> ParsePointIds(const std::string& json) {
  std::vector<int64_t> ids;
  size_t i = 0;
  auto skip = [&] {
    while (i < json.size() && json[i] == ' ') ++i;
  };
  skip();
  if (i >= json.size() || json[i] != '[') {
    return DataLossError("stored point_ids is not a list");
  }
  ++i;
  skip();
  if (i < json.size() && json[i] == ']') return ids;
  while (i < json.size()) {
    skip();
    size_t used = 0;
    try {
      ids.push_back(std::stoll(json.substr(i, 24), &used));
    } catch (const std::exception&) {
      return DataLossError("stored point_ids is damaged");
    }
    i += used;
    skip();
    if (i < json.size() && json[i] == ',') {
      ++i;
      continue;
    }
    if (i < json.size() && json[i] == ']') return ids;
    break;
  }
  return DataLossError("stored point_ids is damaged");
}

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
  switch (st.Int64(37)) {
    case 2:
      c.state = CalibrationState::kActive;
      break;
    case 3:
      c.state = CalibrationState::kSuperseded;
      break;
    case 4:
      c.state = CalibrationState::kRejected;
      break;
    default:
      c.state = CalibrationState::kCandidate;
      break;
  }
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
  StatusOr<StatementRef> st =
      c.Prepare("SELECT " HC_CELL_COLUMNS " FROM cells WHERE id = ?1");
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
StatusOr<Session> SelectSession(Connection& c, const std::string& cell,
                              int64_t session) {
  {
    StatusOr<StatementRef> st =
        c.Prepare(HC_SESSION_SELECT "WHERE s.cell_id = ?1 AND s.id = ?2");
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

StatusOr<Point> SelectPoint(Connection& c, const std::string& cell,
                          int64_t session, int64_t point) {
  {
    StatusOr<StatementRef> st =
        c.Prepare(HC_POINT_SELECT
                  "WHERE p.cell_id = ?1 AND p.session_id = ?2 AND p.id = ?3");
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
StatusOr<std::optional<ActivationEvent>> LatestActivation(
    Connection& c, const std::string& cell) {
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

StatusOr<std::optional<int64_t>> ActiveVersion(Connection& c,
                                             const std::string& cell) {
  StatusOr<std::optional<ActivationEvent>> latest = LatestActivation(c, cell);
  if (!latest.ok()) return latest.status();
  if (!latest->has_value()) return std::optional<int64_t>();
  return std::optional<int64_t>((*latest)->version);
}

StatusOr<Calibration> SelectCalibration(Connection& c, const std::string& cell,
                                      int64_t version) {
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
Status CheckJson(Connection& c, const std::string& text,
                 const std::string& field) {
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

// --- the store ---------------------------------------------------------------

class SqliteStore final : public Store {
 public:
  SqliteStore(std::string path, SqliteOptions options,
              std::unique_ptr<Connection> writer)
      : path_(std::move(path)),
        options_(std::move(options)),
        writer_(std::move(writer)) {
    if (!options_.clock_us) options_.clock_us = SystemClockUs;
    if (options_.max_readers < 1) options_.max_readers = 1;
  }

  std::string Describe() const override {
    return std::string("sqlite ") + sqlite3_libversion() + ", schema " +
           std::to_string(internal::kLatestSchemaVersion) + ", " + path_;
  }

  Status Ping() override {
    StatusOr<int> one = Read<int>([](Connection& c) -> StatusOr<int> {
      StatusOr<int64_t> v = c.QueryInt("SELECT 1");
      if (!v.ok()) return v.status();
      return static_cast<int>(*v);
    });
    if (!one.ok()) return one.status();
    return OkStatus();
  }

  // --- cells ---------------------------------------------------------------

  StatusOr<Cell> CreateCell(const Cell& cell, const std::string& peer) override {
    Status id = CheckCellId(cell.id);
    if (!id.ok()) return id;
    if (cell.robot1.mount.empty() || cell.robot2.mount.empty()) {
      return InvalidArgumentError("both robots need a mount");
    }
    Status finite =
        CheckFinite(cell.robot1.tool_offset_mm, "robot1.tool_offset_mm");
    if (finite.ok()) {
      finite = CheckFinite(cell.robot2.tool_offset_mm, "robot2.tool_offset_mm");
    }
    if (!finite.ok()) return finite;
    return Write<Cell>([&](Connection& c) -> StatusOr<Cell> {
      StatusOr<bool> exists = CellExists(c, cell.id);
      if (!exists.ok()) return exists.status();
      if (*exists) {
        return AlreadyExistsError(CellName(cell.id) + " already exists");
      }
      StatusOr<StatementRef> st = c.Prepare(
          "INSERT INTO cells (" HC_CELL_COLUMNS
          ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, "
          "?14, ?15, ?16, ?17)");
      if (!st.ok()) return st.status();
      const Robot& r1 = cell.robot1;
      const Robot& r2 = cell.robot2;
      Status bound = (*st)->BindAll(
          cell.id, cell.display_name, cell.description, r1.name, r1.model,
          r1.mount, r1.tool_offset_mm[0], r1.tool_offset_mm[1],
          r1.tool_offset_mm[2], r2.name, r2.model, r2.mount,
          r2.tool_offset_mm[0], r2.tool_offset_mm[1], r2.tool_offset_mm[2],
          cell.created_by, options_.clock_us());
      if (!bound.ok()) return bound;
      Status run = (*st)->Run();
      if (!run.ok()) return run.Annotated(CellName(cell.id));
      StatusOr<Cell> created = SelectCell(c, cell.id);
      if (!created.ok()) return created;
      Status audit = AppendAudit(
          c, {cell.id, created->create_time_us, cell.created_by, peer,
              "CreateCell", CellName(cell.id),
              JsonObject()
                  .Add("robot1_mount", cell.robot1.mount)
                  .Add("robot2_mount", cell.robot2.mount)
                  .str()});
      if (!audit.ok()) return audit;
      return created;
    });
  }

  StatusOr<Cell> GetCell(const std::string& cell_id) override {
    return Read<Cell>(
        [&](Connection& c) -> StatusOr<Cell> { return SelectCell(c, cell_id); });
  }

  StatusOr<Page<Cell>> ListCells(int page_size,
                               const std::string& page_token) override {
    StatusOr<int> size = EffectivePageSize(page_size);
    if (!size.ok()) return size.status();
    std::string after;
    if (!page_token.empty()) {
      StatusOr<std::string> cursor = ParsePageToken(page_token, "cells");
      if (!cursor.ok()) return cursor.status();
      after = *cursor;
    }
    return Read<Page<Cell>>([&](Connection& c) -> StatusOr<Page<Cell>> {
      StatusOr<StatementRef> st =
          c.Prepare("SELECT " HC_CELL_COLUMNS
                    " FROM cells WHERE id > ?1 ORDER BY id LIMIT ?2");
      if (!st.ok()) return st.status();
      Status bound = (*st)->BindAll(after, *size + 1);
      if (!bound.ok()) return bound;
      Page<Cell> page;
      return CollectPage<Cell>(
          **st, *size, &page,
          [](internal::Statement& s) -> StatusOr<Cell> { return ReadCell(s); },
          [](const Cell& last) { return MakePageToken("cells", last.id); });
    });
  }

  // --- sessions ------------------------------------------------------------

  StatusOr<Session> CreateSession(const Session& session,
                                const std::string& peer) override {
    Status finite = CheckFinite(session.tool_offset1_mm, "tool_offset1_mm");
    if (finite.ok()) {
      finite = CheckFinite(session.tool_offset2_mm, "tool_offset2_mm");
    }
    if (!finite.ok()) return finite;
    return Write<Session>([&](Connection& c) -> StatusOr<Session> {
      StatusOr<Cell> cell = SelectCell(c, session.cell_id);
      if (!cell.ok()) return cell.status();
      Session s = session;
      if (s.mount1.empty()) {
        s.mount1 = cell->robot1.mount;
        s.tool_offset1_mm = cell->robot1.tool_offset_mm;
      }
      if (s.mount2.empty()) {
        s.mount2 = cell->robot2.mount;
        s.tool_offset2_mm = cell->robot2.tool_offset_mm;
      }
      StatusOr<StatementRef> next = c.Prepare(
          "SELECT coalesce(max(id), 0) + 1 FROM sessions WHERE cell_id = ?1");
      if (!next.ok()) return next.status();
      Status bound = (*next)->BindAll(s.cell_id);
      if (!bound.ok()) return bound;
      StatusOr<bool> row = (*next)->Step();
      if (!row.ok()) return row.status();
      const int64_t id = (*next)->Int64(0);

      StatusOr<StatementRef> st = c.Prepare(
          "INSERT INTO sessions (cell_id, id, state, description, mount1, "
          "mount2, tool1_x, tool1_y, tool1_z, tool2_x, tool2_y, tool2_z, "
          "opened_by, open_time) VALUES (?1, ?2, 1, ?3, ?4, ?5, ?6, ?7, ?8, "
          "?9, ?10, ?11, ?12, ?13)");
      if (!st.ok()) return st.status();
      bound = (*st)->BindAll(s.cell_id, id, s.description, s.mount1, s.mount2,
                             s.tool_offset1_mm[0], s.tool_offset1_mm[1],
                             s.tool_offset1_mm[2], s.tool_offset2_mm[0],
                             s.tool_offset2_mm[1], s.tool_offset2_mm[2],
                             s.opened_by, options_.clock_us());
      if (!bound.ok()) return bound;
      Status run = (*st)->Run();
      if (!run.ok()) return run.Annotated(SessionName(s.cell_id, id));
      StatusOr<Session> created = SelectSession(c, s.cell_id, id);
      if (!created.ok()) return created;
      Status audit = AppendAudit(
          c, {s.cell_id, created->open_time_us, s.opened_by, peer,
              "CreateSession", SessionName(s.cell_id, id),
              JsonObject()
                  .Add("mount1", s.mount1)
                  .Add("mount2", s.mount2)
                  .str()});
      if (!audit.ok()) return audit;
      return created;
    });
  }

  StatusOr<Session> GetSession(const std::string& cell_id,
                             int64_t session_id) override {
    return Read<Session>([&](Connection& c) -> StatusOr<Session> {
      return SelectSession(c, cell_id, session_id);
    });
  }

  StatusOr<Page<Session>> ListSessions(const std::string& cell_id, int page_size,
                                     const std::string& page_token) override {
    StatusOr<int> size = EffectivePageSize(page_size);
    if (!size.ok()) return size.status();
    const std::string fingerprint = "sessions|" + cell_id;
    int64_t before = kMaxInt64;
    if (!page_token.empty()) {
      StatusOr<int64_t> cursor = ParseIntCursor(page_token, fingerprint);
      if (!cursor.ok()) return cursor.status();
      before = *cursor;
    }
    return Read<Page<Session>>([&](Connection& c) -> StatusOr<Page<Session>> {
      Status cell = RequireCell(c, cell_id);
      if (!cell.ok()) return cell;
      StatusOr<StatementRef> st = c.Prepare(HC_SESSION_SELECT
                                          "WHERE s.cell_id = ?1 AND s.id < ?2 "
                                          "ORDER BY s.id DESC LIMIT ?3");
      if (!st.ok()) return st.status();
      Status bound = (*st)->BindAll(cell_id, before, *size + 1);
      if (!bound.ok()) return bound;
      Page<Session> page;
      return CollectPage<Session>(
          **st, *size, &page,
          [](internal::Statement& s) -> StatusOr<Session> {
            return ReadSession(s);
          },
          [&](const Session& last) {
            return MakePageToken(fingerprint, std::to_string(last.id));
          });
    });
  }

  StatusOr<Session> CloseSession(const std::string& cell_id, int64_t session_id,
                               const std::string& actor,
                               const std::string& peer) override {
    return Write<Session>([&](Connection& c) -> StatusOr<Session> {
      StatusOr<Session> s = SelectSession(c, cell_id, session_id);
      if (!s.ok()) return s.status();
      if (s->state == SessionState::kClosed) {
        return FailedPreconditionError(SessionName(cell_id, session_id) +
                                  " is already closed");
      }
      StatusOr<StatementRef> st = c.Prepare(
          "UPDATE sessions SET state = 2, close_time = ?3, closed_by = ?4 "
          "WHERE cell_id = ?1 AND id = ?2 AND state = 1");
      if (!st.ok()) return st.status();
      Status bound =
          (*st)->BindAll(cell_id, session_id, options_.clock_us(), actor);
      if (!bound.ok()) return bound;
      Status run = (*st)->Run();
      if (!run.ok()) {
        return run.Annotated(SessionName(cell_id, session_id));
      }
      if (sqlite3_changes(c.raw()) != 1) {
        return Status(
            StatusCode::kInternal,
            "closing " + SessionName(cell_id, session_id) + " changed no row");
      }
      StatusOr<Session> closed = SelectSession(c, cell_id, session_id);
      if (!closed.ok()) return closed;
      Status audit = AppendAudit(
          c, {cell_id, closed->close_time_us.value_or(0), actor, peer,
              "CloseSession", SessionName(cell_id, session_id),
              JsonObject().Add("points", closed->point_count).str()});
      if (!audit.ok()) return audit;
      return closed;
    });
  }

  // --- points --------------------------------------------------------------

  StatusOr<AddPointsResult> AddPoints(const std::string& cell_id,
                                    int64_t session_id,
                                    const std::string& request_id,
                                    const std::vector<NewPoint>& points,
                                    const std::string& actor,
                                    const std::string& source,
                                    const std::string& peer) override {
    if (request_id.size() > kMaxRequestIdLength) {
      return InvalidArgumentError("request_id is longer than 128 characters");
    }
    if (points.empty()) return InvalidArgumentError("no points to add");
    if (points.size() > static_cast<size_t>(kMaxPointsPerBatch)) {
      return InvalidArgumentError("a batch has at most " +
                             std::to_string(kMaxPointsPerBatch) +
                             " points; split it");
    }
    for (size_t i = 0; i < points.size(); ++i) {
      const std::string at = "points[" + std::to_string(i) + "].";
      Status finite = CheckFinite(points[i].p1_mm, at + "p1_mm");
      if (finite.ok()) finite = CheckFinite(points[i].p2_mm, at + "p2_mm");
      if (!finite.ok()) return finite;
    }
    return Write<AddPointsResult>(
        [&](Connection& c) -> StatusOr<AddPointsResult> {
          for (size_t i = 0; i < points.size(); ++i) {
            const std::string at = "points[" + std::to_string(i) + "].";
            Status json =
                CheckJson(c, points[i].raw_pose1_json, at + "raw_pose1_json");
            if (json.ok()) {
              json =
                  CheckJson(c, points[i].raw_pose2_json, at + "raw_pose2_json");
            }
            if (!json.ok()) return json;
          }
          StatusOr<Session> s = SelectSession(c, cell_id, session_id);
          if (!s.ok()) return s.status();
          if (!request_id.empty()) {
            StatusOr<std::optional<AddPointsResult>> replay =
                Replay(c, cell_id, session_id, request_id, points);
            if (!replay.ok()) return replay.status();
            if (replay->has_value()) return std::move(**replay);
          }
          if (s->state != SessionState::kOpen) {
            return FailedPreconditionError(SessionName(cell_id, session_id) +
                                      " is closed; open a new session");
          }
          if (s->point_count + static_cast<int64_t>(points.size()) >
              kMaxPointsPerSession) {
            return Status(
                StatusCode::kResourceExhausted,
                SessionName(cell_id, session_id) + " holds " +
                    std::to_string(s->point_count) + " points; adding " +
                    std::to_string(points.size()) + " would pass the limit of " +
                    std::to_string(kMaxPointsPerSession) +
                    " points per session; open a new session");
          }
          return InsertPoints(c, cell_id, session_id, request_id, points, actor,
                              source, peer);
        });
  }

  StatusOr<Page<Point>> ListPoints(const std::string& cell_id, int64_t session_id,
                                 int page_size,
                                 const std::string& page_token) override {
    StatusOr<int> size = EffectivePageSize(page_size);
    if (!size.ok()) return size.status();
    const std::string fingerprint =
        "points|" + cell_id + "|" + std::to_string(session_id);
    int64_t after = 0;
    if (!page_token.empty()) {
      StatusOr<int64_t> cursor = ParseIntCursor(page_token, fingerprint);
      if (!cursor.ok()) return cursor.status();
      after = *cursor;
    }
    return Read<Page<Point>>([&](Connection& c) -> StatusOr<Page<Point>> {
      StatusOr<Session> s = SelectSession(c, cell_id, session_id);
      if (!s.ok()) return s.status();
      StatusOr<StatementRef> st = PreparePointList(c);
      if (!st.ok()) return st.status();
      Status bound = (*st)->BindAll(cell_id, session_id, after, *size + 1);
      if (!bound.ok()) return bound;
      Page<Point> page;
      return CollectPage<Point>(
          **st, *size, &page,
          [](internal::Statement& r) -> StatusOr<Point> { return ReadPoint(r); },
          [&](const Point& last) {
            return MakePageToken(fingerprint, std::to_string(last.id));
          });
    });
  }

  StatusOr<std::vector<Point>> GetAllPoints(const std::string& cell_id,
                                          int64_t session_id) override {
    return Read<std::vector<Point>>(
        [&](Connection& c) -> StatusOr<std::vector<Point>> {
          StatusOr<Session> s = SelectSession(c, cell_id, session_id);
          if (!s.ok()) return s.status();
          StatusOr<StatementRef> st = PreparePointList(c);
          if (!st.ok()) return st.status();
          Status bound = (*st)->BindAll(cell_id, session_id, 0, -1);
          if (!bound.ok()) return bound;
          std::vector<Point> points;
          while (true) {
            StatusOr<bool> row = (*st)->Step();
            if (!row.ok()) return row.status();
            if (!*row) break;
            points.push_back(ReadPoint(**st));
          }
          Status columns = (*st)->CheckColumns();
          if (!columns.ok()) return columns;
          return points;
        });
  }

  StatusOr<Point> ExcludePoint(const std::string& cell_id, int64_t session_id,
                             int64_t point_id, const std::string& reason,
                             const std::string& actor,
                             const std::string& peer) override {
    return Write<Point>([&](Connection& c) -> StatusOr<Point> {
      StatusOr<Point> p = SelectPoint(c, cell_id, session_id, point_id);
      if (!p.ok()) return p.status();
      if (p->excluded) {
        return Status(
            StatusCode::kAlreadyExists,
            PointName(cell_id, session_id, point_id) + " is already excluded");
      }
      StatusOr<StatementRef> st = c.Prepare(
          "INSERT INTO point_exclusions (cell_id, session_id, point_id, "
          "reason, actor, exclusion_time) VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
      if (!st.ok()) return st.status();
      Status bound = (*st)->BindAll(cell_id, session_id, point_id, reason,
                                    actor, options_.clock_us());
      if (!bound.ok()) return bound;
      Status run = (*st)->Run();
      if (!run.ok()) {
        return run.Annotated(PointName(cell_id, session_id, point_id));
      }
      StatusOr<Point> excluded = SelectPoint(c, cell_id, session_id, point_id);
      if (!excluded.ok()) return excluded;
      Status audit = AppendAudit(
          c, {cell_id, excluded->exclusion_time_us, actor, peer, "ExcludePoint",
              PointName(cell_id, session_id, point_id),
              JsonObject().Add("reason", reason).str()});
      if (!audit.ok()) return audit;
      return excluded;
    });
  }

  // --- calibrations --------------------------------------------------------

  StatusOr<Calibration> InsertCalibration(const Calibration& record,
                                        const std::string& peer) override {
    Status valid = ValidateCalibration(record);
    if (!valid.ok()) return valid;
    return Write<Calibration>([&](Connection& c) -> StatusOr<Calibration> {
      const Calibration& r = record;
      const std::pair<const std::string*, const char*> json_fields[] = {
          {&r.options_json, "options_json"},
          {&r.residuals_json, "residuals_json"},
          {&r.uncertainty_json, "uncertainty_json"},
          {&r.diagnostics_json, "diagnostics_json"},
      };
      for (const auto& [text, field] : json_fields) {
        Status json = CheckJson(c, *text, field);
        if (!json.ok()) return json;
      }
      Status cell = RequireCell(c, r.cell_id);
      if (!cell.ok()) return cell;
      const std::string ids_json = PointIdsJson(r.point_ids);
      if (r.session_id.has_value()) {
        StatusOr<Session> s = SelectSession(c, r.cell_id, *r.session_id);
        if (!s.ok()) return s.status();
        Status points = RequirePoints(c, r.cell_id, *r.session_id, ids_json);
        if (!points.ok()) return points;
      }
      // Next version, and a create time that never goes backwards.
      int64_t version = 1;
      int64_t now = options_.clock_us();
      {
        StatusOr<StatementRef> last = c.Prepare(internal::kLastCalibrationSql);
        if (!last.ok()) return last.status();
        Status bound = (*last)->BindAll(r.cell_id);
        if (!bound.ok()) return bound;
        StatusOr<bool> row = (*last)->Step();
        if (!row.ok()) return row.status();
        if (*row) {
          version = (*last)->Int64(0) + 1;
          now = std::max(now, (*last)->Int64(1));
        }
      }
      StatusOr<StatementRef> st = c.Prepare(
          "INSERT INTO calibrations (cell_id, version, session_id, r11, r12, "
          "r13, r21, r22, r23, r31, r32, r33, tx, ty, tz, qw, qx, qy, qz, "
          "euler_z1_deg, euler_y_deg, euler_z2_deg, model, estimator, "
          "options, point_ids, point_count, point_set_sha256, residuals, "
          "uncertainty, diagnostics, solver_summary, label, author, "
          "create_time) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, "
          "?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24, "
          "?25, ?26, ?27, ?28, ?29, ?30, ?31, ?32, ?33, ?34, ?35)");
      if (!st.ok()) return st.status();
      const auto& m = r.b1_R_b2;
      const auto& t = r.b1_t_b2_mm;
      const auto& q = r.quaternion_wxyz;
      const auto& e = r.euler_zyz_deg;
      Status bound = (*st)->BindAll(
          r.cell_id, version, r.session_id, m[0], m[1], m[2], m[3], m[4], m[5],
          m[6], m[7], m[8], t[0], t[1], t[2], q[0], q[1], q[2], q[3], e[0],
          e[1], e[2], r.model, r.estimator, TextOrNull{r.options_json},
          ids_json, static_cast<int64_t>(r.point_ids.size()),
          r.point_set_sha256, TextOrNull{r.residuals_json},
          TextOrNull{r.uncertainty_json}, TextOrNull{r.diagnostics_json},
          r.solver_summary, r.label, r.author, now);
      if (!bound.ok()) return bound;
      Status run = (*st)->Run();
      if (!run.ok()) {
        return run.Annotated(CalibrationName(r.cell_id, version));
      }
      Status audit = AppendAudit(
          c, {r.cell_id, now, r.author, peer, "CreateCalibration",
              CalibrationName(r.cell_id, version),
              JsonObject()
                  .Add("version", version)
                  .Add("session", r.session_id)
                  .Add("estimator", r.estimator)
                  .Add("model", r.model)
                  .Add("points", static_cast<int64_t>(r.point_ids.size()))
                  .Add("label", r.label)
                  .str()});
      if (!audit.ok()) return audit;
      return SelectCalibration(c, r.cell_id, version);
    });
  }

  StatusOr<Calibration> GetCalibration(const std::string& cell_id,
                                     int64_t version) override {
    return Read<Calibration>([&](Connection& c) -> StatusOr<Calibration> {
      return SelectCalibration(c, cell_id, version);
    });
  }

  StatusOr<ActiveCalibration> GetActiveCalibration(
      const std::string& cell_id, std::optional<int64_t> at_time_us) override {
    return Read<ActiveCalibration>(
        [&](Connection& c) -> StatusOr<ActiveCalibration> {
          Status cell = RequireCell(c, cell_id);
          if (!cell.ok()) return cell;
          std::optional<ActivationEvent> event;
          if (!at_time_us.has_value()) {
            StatusOr<std::optional<ActivationEvent>> latest =
                LatestActivation(c, cell_id);
            if (!latest.ok()) return latest.status();
            event = std::move(*latest);
            if (!event.has_value()) {
              return Status(
                  StatusCode::kNotFound,
                  CellName(cell_id) + " has no active calibration yet");
            }
          } else {
            StatusOr<StatementRef> st = c.Prepare(internal::kActiveAtSql);
            if (!st.ok()) return st.status();
            Status bound = (*st)->BindAll(cell_id, *at_time_us);
            if (!bound.ok()) return bound;
            StatusOr<bool> row = (*st)->Step();
            if (!row.ok()) return row.status();
            if (!*row) {
              return NotFoundError("no calibration of " + CellName(cell_id) +
                                   " was active at " +
                                   std::to_string(*at_time_us) +
                                   " us (before its first activation)");
            }
            event = ReadActivation(**st);
            Status columns = (*st)->CheckColumns();
            if (!columns.ok()) return columns;
          }
          StatusOr<Calibration> calibration =
              SelectCalibration(c, cell_id, event->version);
          if (!calibration.ok()) return calibration.status();
          return ActiveCalibration{std::move(*calibration), std::move(*event)};
        });
  }

  StatusOr<Page<Calibration>> ListCalibrations(
      const std::string& cell_id, const CalibrationFilter& filter,
      int page_size, const std::string& page_token) override {
    StatusOr<int> size = EffectivePageSize(page_size);
    if (!size.ok()) return size.status();
    const int state =
        filter.state.has_value() ? static_cast<int>(*filter.state) : 0;
    auto opt = [](const std::optional<int64_t>& v) {
      return v.has_value() ? std::to_string(*v) : std::string("-");
    };
    const std::string fingerprint =
        "calibrations|" + cell_id + "|" + opt(filter.since_us) + "|" +
        opt(filter.until_us) + "|" + std::to_string(state) + "|" +
        (filter.view == CalibrationView::kFull ? "full" : "basic");
    int64_t below = kMaxInt64;  // versions < below
    if (!page_token.empty()) {
      StatusOr<int64_t> cursor = ParseIntCursor(page_token, fingerprint);
      if (!cursor.ok()) return cursor.status();
      below = *cursor;
    }
    return Read<Page<Calibration>>(
        [&](Connection& c) -> StatusOr<Page<Calibration>> {
          Status cell = RequireCell(c, cell_id);
          if (!cell.ok()) return cell;
          // Create times never decrease with the version, so the time
          // window is a version range, found with two index seeks.
          int64_t lo = 1;
          int64_t hi = below - 1;
          if (filter.since_us.has_value()) {
            StatusOr<std::optional<int64_t>> v =
                FirstVersionAtOrAfter(c, cell_id, *filter.since_us);
            if (!v.ok()) return v.status();
            lo = v->has_value() ? **v : kMaxInt64;
          }
          if (filter.until_us.has_value()) {
            StatusOr<std::optional<int64_t>> v =
                LastVersionBefore(c, cell_id, *filter.until_us);
            if (!v.ok()) return v.status();
            hi = std::min(hi, v->has_value() ? **v : int64_t{0});
          }
          Page<Calibration> page;
          if (lo > hi) return page;
          StatusOr<std::optional<int64_t>> active = ActiveVersion(c, cell_id);
          if (!active.ok()) return active.status();
          StatusOr<StatementRef> st = c.Prepare(internal::kListCalibrationsSql);
          if (!st.ok()) return st.status();
          const int full = filter.view == CalibrationView::kFull ? 1 : 0;
          Status bound =
              (*st)->BindAll(cell_id, *active, full, lo, hi, state, *size + 1);
          if (!bound.ok()) return bound;
          return CollectPage<Calibration>(
              **st, *size, &page, ReadCalibration,
              [&](const Calibration& last) {
                return MakePageToken(fingerprint, std::to_string(last.version));
              });
        });
  }

  StatusOr<ActivationEvent> Activate(const std::string& cell_id, int64_t version,
                                   const std::string& actor,
                                   const std::string& reason,
                                   const std::string& peer) override {
    return Write<ActivationEvent>(
        [&](Connection& c) -> StatusOr<ActivationEvent> {
          StatusOr<Calibration> target = SelectCalibration(c, cell_id, version);
          if (!target.ok()) return target.status();
          if (target->state == CalibrationState::kRejected) {
            return FailedPreconditionError(CalibrationName(cell_id, version) +
                                      " was rejected and cannot be activated");
          }
          if (target->state == CalibrationState::kActive) {
            return AlreadyExistsError(CalibrationName(cell_id, version) +
                                 " is already the active calibration");
          }
          StatusOr<std::optional<ActivationEvent>> latest =
              LatestActivation(c, cell_id);
          if (!latest.ok()) return latest.status();
          ActivationEvent e;
          e.cell_id = cell_id;
          e.seq = 1;
          e.version = version;
          e.activated_time_us = options_.clock_us();
          e.actor = actor;
          e.reason = reason;
          if (latest->has_value()) {
            const ActivationEvent& prev = **latest;
            e.seq = prev.seq + 1;
            e.activated_time_us =
                std::max(e.activated_time_us, prev.activated_time_us);
            e.previous_version = prev.version;
          }
          StatusOr<StatementRef> st =
              c.Prepare("INSERT INTO activations (" HC_ACTIVATION_COLUMNS
                        ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)");
          if (!st.ok()) return st.status();
          Status bound =
              (*st)->BindAll(e.cell_id, e.seq, e.version, e.activated_time_us,
                             e.actor, e.reason, e.previous_version);
          if (!bound.ok()) return bound;
          Status run = (*st)->Run();
          if (!run.ok()) {
            return run.Annotated("activate " + CalibrationName(cell_id, version));
          }
          Status audit = AppendAudit(
              c, {cell_id, e.activated_time_us, actor, peer,
                  "ActivateCalibration", CalibrationName(cell_id, version),
                  JsonObject()
                      .Add("version", version)
                      .Add("previous_version", e.previous_version)
                      .Add("sequence", e.seq)
                      .Add("reason", reason)
                      .str()});
          if (!audit.ok()) return audit;
          return e;
        });
  }

  StatusOr<Rejection> Reject(const std::string& cell_id, int64_t version,
                           const std::string& actor,
                           const std::string& reason,
                           const std::string& peer) override {
    return Write<Rejection>([&](Connection& c) -> StatusOr<Rejection> {
      StatusOr<Calibration> target = SelectCalibration(c, cell_id, version);
      if (!target.ok()) return target.status();
      if (target->state == CalibrationState::kRejected) {
        return Status(
            StatusCode::kAlreadyExists,
            CalibrationName(cell_id, version) + " is already rejected");
      }
      if (target->state == CalibrationState::kActive) {
        return FailedPreconditionError(
            CalibrationName(cell_id, version) +
            " is the active calibration; activate another version first");
      }
      Rejection r{cell_id, version, options_.clock_us(), actor, reason};
      StatusOr<StatementRef> st = c.Prepare(
          "INSERT INTO rejections (cell_id, version, reject_time, actor, "
          "reason) VALUES (?1, ?2, ?3, ?4, ?5)");
      if (!st.ok()) return st.status();
      Status bound = (*st)->BindAll(r.cell_id, r.version, r.reject_time_us,
                                    r.actor, r.reason);
      if (!bound.ok()) return bound;
      Status run = (*st)->Run();
      if (!run.ok()) {
        return run.Annotated("reject " + CalibrationName(cell_id, version));
      }
      Status audit = AppendAudit(
          c, {cell_id, r.reject_time_us, actor, peer, "RejectCalibration",
              CalibrationName(cell_id, version),
              JsonObject().Add("version", version).Add("reason", reason).str()});
      if (!audit.ok()) return audit;
      return r;
    });
  }

  StatusOr<std::vector<ActivationEvent>> ListActivations(
      const std::string& cell_id, int64_t after_seq, int limit) override {
    if (limit < 0) return InvalidArgumentError("limit must not be negative");
    if (limit == 0 || limit > kDefaultActivationLimit) {
      limit = kDefaultActivationLimit;
    }
    return Read<std::vector<ActivationEvent>>(
        [&](Connection& c) -> StatusOr<std::vector<ActivationEvent>> {
          Status cell = RequireCell(c, cell_id);
          if (!cell.ok()) return cell;
          StatusOr<StatementRef> st =
              c.Prepare("SELECT " HC_ACTIVATION_COLUMNS
                        " FROM activations WHERE cell_id = ?1 AND seq > ?2 "
                        "ORDER BY seq LIMIT ?3");
          if (!st.ok()) return st.status();
          Status bound = (*st)->BindAll(cell_id, after_seq, limit);
          if (!bound.ok()) return bound;
          std::vector<ActivationEvent> events;
          while (true) {
            StatusOr<bool> row = (*st)->Step();
            if (!row.ok()) return row.status();
            if (!*row) break;
            events.push_back(ReadActivation(**st));
          }
          Status columns = (*st)->CheckColumns();
          if (!columns.ok()) return columns;
          return events;
        });
  }

  // --- audit ---------------------------------------------------------------

  StatusOr<Page<AuditEvent>> ListAuditEvents(
      const std::string& cell_id, int page_size,
      const std::string& page_token) override {
    StatusOr<int> size = EffectivePageSize(page_size);
    if (!size.ok()) return size.status();
    const std::string fingerprint = "audit|" + cell_id;
    int64_t before = kMaxInt64;
    if (!page_token.empty()) {
      StatusOr<int64_t> cursor = ParseIntCursor(page_token, fingerprint);
      if (!cursor.ok()) return cursor.status();
      before = *cursor;
    }
    return Read<Page<AuditEvent>>(
        [&](Connection& c) -> StatusOr<Page<AuditEvent>> {
          Status cell = RequireCell(c, cell_id);
          if (!cell.ok()) return cell;
          StatusOr<StatementRef> st = c.Prepare(
              "SELECT seq, cell_id, event_time, actor, peer, action, "
              "resource, details FROM audit_events "
              "WHERE cell_id = ?1 AND seq < ?2 ORDER BY seq DESC LIMIT ?3");
          if (!st.ok()) return st.status();
          Status bound = (*st)->BindAll(cell_id, before, *size + 1);
          if (!bound.ok()) return bound;
          Page<AuditEvent> page;
          return CollectPage<AuditEvent>(
              **st, *size, &page,
              [](internal::Statement& r) -> StatusOr<AuditEvent> {
                AuditEvent e;
                e.seq = r.Int64(0);
                e.cell_id = r.Text(1);
                e.time_us = r.Int64(2);
                e.actor = r.Text(3);
                e.peer = r.Text(4);
                e.action = r.Text(5);
                e.resource = r.Text(6);
                e.details_json = r.Text(7);
                return e;
              },
              [&](const AuditEvent& last) {
                return MakePageToken(fingerprint, std::to_string(last.seq));
              });
        });
  }

 private:
  // --- transactions on leased connections ----------------------------------

  // Runs body(connection) in a read transaction on a pooled reader.
  template <typename T, typename Body>
  StatusOr<T> Read(Body&& body) {
    std::unique_ptr<Connection> connection;
    {
      std::unique_lock<std::mutex> lock(readers_mu_);
      readers_cv_.wait(lock, [&] {
        return !idle_readers_.empty() || open_readers_ < options_.max_readers;
      });
      if (!idle_readers_.empty()) {
        connection = std::move(idle_readers_.back());
        idle_readers_.pop_back();
      } else {
        ++open_readers_;
      }
    }
    if (connection == nullptr) {
      ConnectionOptions copts;
      copts.busy_timeout_ms = options_.busy_timeout_ms;
      copts.reader = true;
      StatusOr<std::unique_ptr<Connection>> opened =
          Connection::Open(path_, copts);
      if (!opened.ok()) {
        ReturnReader(nullptr);
        return opened.status();
      }
      connection = std::move(*opened);
    }
    StatusOr<T> result =
        RunInTransaction<T>(*connection, Transaction::Mode::kRead, body);
    ReturnReader(std::move(connection));
    return result;
  }

  void ReturnReader(std::unique_ptr<Connection> connection) {
    std::lock_guard<std::mutex> lock(readers_mu_);
    if (connection != nullptr && !connection->broken()) {
      idle_readers_.push_back(std::move(connection));
    } else {
      --open_readers_;  // a broken one is closed and replaced on demand
    }
    readers_cv_.notify_one();
  }

  // Runs body(connection) in a BEGIN IMMEDIATE transaction on the writer.
  template <typename T, typename Body>
  StatusOr<T> Write(Body&& body) {
    std::lock_guard<std::mutex> lock(writer_mu_);
    if (writer_ == nullptr || writer_->broken()) {
      writer_.reset();
      ConnectionOptions copts;
      copts.busy_timeout_ms = options_.busy_timeout_ms;
      copts.create_if_missing = false;
      StatusOr<std::unique_ptr<Connection>> opened =
          Connection::Open(path_, copts);
      if (!opened.ok()) return opened.status();
      writer_ = std::move(*opened);
    }
    return RunInTransaction<T>(*writer_, Transaction::Mode::kWrite, body);
  }

  template <typename T, typename Body>
  static StatusOr<T> RunInTransaction(Connection& connection,
                                    Transaction::Mode mode, Body& body) {
    StatusOr<Transaction> tx = Transaction::Begin(connection, mode);
    if (!tx.ok()) return tx.status();
    StatusOr<T> result = body(connection);
    if (!result.ok()) return result;  // ~Transaction rolls back
    Status commit = tx->Commit();
    if (!commit.ok()) return commit;
    return result;
  }

  // Reads up to `size` rows into page (the statement was bound with
  // LIMIT size + 1); a row beyond them means there is a next page.
  template <typename T, typename ReadRow, typename TokenOf>
  static StatusOr<Page<T>> CollectPage(internal::Statement& st, int size,
                                     Page<T>* page, ReadRow&& read_row,
                                     TokenOf&& token_of) {
    while (true) {
      StatusOr<bool> row = st.Step();
      if (!row.ok()) return row.status();
      if (!*row) break;
      if (static_cast<int>(page->items.size()) == size) {
        page->next_page_token = token_of(page->items.back());
        break;
      }
      StatusOr<T> item = read_row(st);
      if (!item.ok()) return item.status();
      page->items.push_back(std::move(*item));
    }
    Status columns = st.CheckColumns();
    if (!columns.ok()) return columns;
    return std::move(*page);
  }

  // --- helpers -------------------------------------------------------------

  static StatusOr<StatementRef> PreparePointList(Connection& c) {
    return c.Prepare(HC_POINT_SELECT
                     "WHERE p.cell_id = ?1 AND p.session_id = ?2 AND p.id > ?3 "
                     "ORDER BY p.id LIMIT ?4");
  }

  // The earlier result of this request_id, or nullopt if it is new.
  static StatusOr<std::optional<AddPointsResult>> Replay(
      Connection& c, const std::string& cell, int64_t session,
      const std::string& request_id, const std::vector<NewPoint>& points) {
    int64_t first = 0;
    int64_t count = 0;
    {
      StatusOr<StatementRef> st = c.Prepare(
          "SELECT first_point_id, point_count FROM point_requests "
          "WHERE cell_id = ?1 AND session_id = ?2 AND request_id = ?3");
      if (!st.ok()) return st.status();
      Status bound = (*st)->BindAll(cell, session, request_id);
      if (!bound.ok()) return bound;
      StatusOr<bool> row = (*st)->Step();
      if (!row.ok()) return row.status();
      if (!*row) return std::optional<AddPointsResult>();
      first = (*st)->Int64(0);
      count = (*st)->Int64(1);
    }
    const Status different = InvalidArgumentError(
        "request_id '" + request_id + "' was already used in " +
        SessionName(cell, session) +
        " for a different batch of points; use a new request_id");
    if (count != static_cast<int64_t>(points.size())) return different;
    StatusOr<StatementRef> st = PreparePointList(c);
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell, session, first - 1, count);
    if (!bound.ok()) return bound;
    AddPointsResult result;
    result.replayed = true;
    for (const NewPoint& want : points) {
      StatusOr<bool> row = (*st)->Step();
      if (!row.ok()) return row.status();
      if (!*row) {
        return DataLossError("points of request_id '" + request_id + "' in " +
                             SessionName(cell, session) + " are missing");
      }
      const Point have = ReadPoint(**st);
      if (have.p1_mm != want.p1_mm || have.p2_mm != want.p2_mm ||
          have.raw_pose1_json != want.raw_pose1_json ||
          have.raw_pose2_json != want.raw_pose2_json) {
        return different;
      }
      result.point_ids.push_back(have.id);
    }
    Status columns = (*st)->CheckColumns();
    if (!columns.ok()) return columns;
    return std::optional<AddPointsResult>(std::move(result));
  }

  StatusOr<AddPointsResult> InsertPoints(Connection& c, const std::string& cell,
                                       int64_t session,
                                       const std::string& request_id,
                                       const std::vector<NewPoint>& points,
                                       const std::string& actor,
                                       const std::string& source,
                                       const std::string& peer) {
    int64_t first = 1;
    {
      StatusOr<StatementRef> st = c.Prepare(
          "SELECT coalesce(max(id), 0) + 1 FROM points "
          "WHERE cell_id = ?1 AND session_id = ?2");
      if (!st.ok()) return st.status();
      Status bound = (*st)->BindAll(cell, session);
      if (!bound.ok()) return bound;
      StatusOr<bool> row = (*st)->Step();
      if (!row.ok()) return row.status();
      first = (*st)->Int64(0);
    }
    const int64_t now = options_.clock_us();
    AddPointsResult result;
    StatusOr<StatementRef> st = c.Prepare(
        "INSERT INTO points (cell_id, session_id, id, p1_x, p1_y, p1_z, p2_x, "
        "p2_y, p2_z, raw_pose1, raw_pose2, request_id, actor, source, "
        "create_time) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, "
        "?12, ?13, ?14, ?15)");
    if (!st.ok()) return st.status();
    for (size_t i = 0; i < points.size(); ++i) {
      const NewPoint& p = points[i];
      const int64_t id = first + static_cast<int64_t>(i);
      Status bound = (*st)->BindAll(
          cell, session, id, p.p1_mm[0], p.p1_mm[1], p.p1_mm[2], p.p2_mm[0],
          p.p2_mm[1], p.p2_mm[2], TextOrNull{p.raw_pose1_json},
          TextOrNull{p.raw_pose2_json}, request_id, actor, source, now);
      if (!bound.ok()) return bound;
      Status run = (*st)->Run();
      if (!run.ok()) return run.Annotated(PointName(cell, session, id));
      (*st)->Reset();
      result.point_ids.push_back(id);
    }
    if (!request_id.empty()) {
      StatusOr<StatementRef> req = c.Prepare(
          "INSERT INTO point_requests (cell_id, session_id, request_id, "
          "first_point_id, point_count, create_time) "
          "VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
      if (!req.ok()) return req.status();
      Status bound = (*req)->BindAll(cell, session, request_id, first,
                                     static_cast<int64_t>(points.size()), now);
      if (!bound.ok()) return bound;
      Status run = (*req)->Run();
      if (!run.ok()) {
        return run.Annotated("request_id '" + request_id + "'");
      }
    }
    Status audit = AppendAudit(
        c, {cell, now, actor, peer, "AddPoints", SessionName(cell, session),
            JsonObject()
                .Add("points", static_cast<int64_t>(points.size()))
                .Add("first_point", first)
                .Add("request_id", request_id)
                .Add("source", source)
                .str()});
    if (!audit.ok()) return audit;
    return result;
  }

  static Status ValidateCalibration(const Calibration& r) {
    Status cell = CheckCellId(r.cell_id);
    if (!cell.ok()) return cell;
    Status finite = CheckFinite(r.b1_R_b2, "b1_R_b2");
    if (finite.ok()) finite = CheckFinite(r.b1_t_b2_mm, "b1_t_b2_mm");
    if (finite.ok()) finite = CheckFinite(r.quaternion_wxyz, "quaternion_wxyz");
    if (finite.ok()) finite = CheckFinite(r.euler_zyz_deg, "euler_zyz_deg");
    if (!finite.ok()) return finite;
    if (r.model.empty()) return InvalidArgumentError("model is empty");
    if (r.estimator.empty()) return InvalidArgumentError("estimator is empty");
    if (!IsLowerHex64(r.point_set_sha256)) {
      return InvalidArgumentError(
          "point_set_sha256 must be 64 lowercase hexadecimal digits");
    }
    if (!r.session_id.has_value() && !r.point_ids.empty()) {
      return InvalidArgumentError("point_ids need a session_id");
    }
    std::unordered_set<int64_t> seen;
    for (int64_t id : r.point_ids) {
      if (!seen.insert(id).second) {
        return InvalidArgumentError("point " + std::to_string(id) +
                               " appears twice in point_ids");
      }
    }
    return OkStatus();
  }

  static Status RequirePoints(Connection& c, const std::string& cell,
                              int64_t session, const std::string& ids_json) {
    StatusOr<StatementRef> st = c.Prepare(
        "SELECT j.value FROM json_each(?3) j WHERE NOT EXISTS (SELECT 1 FROM "
        "points p WHERE p.cell_id = ?1 AND p.session_id = ?2 AND p.id = "
        "j.value) LIMIT 1");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell, session, ids_json);
    if (!bound.ok()) return bound;
    StatusOr<bool> row = (*st)->Step();
    if (!row.ok()) return row.status();
    if (*row) {
      return FailedPreconditionError(
          PointName(cell, session, (*st)->Int64(0)) +
          " does not exist; a calibration must name points of its session");
    }
    return OkStatus();
  }

  static StatusOr<std::optional<int64_t>> FirstVersionAtOrAfter(
      Connection& c, const std::string& cell, int64_t time) {
    StatusOr<StatementRef> st = c.Prepare(internal::kFirstVersionAtOrAfterSql);
    return OneOptionalInt(st, cell, time);
  }

  static StatusOr<std::optional<int64_t>> LastVersionBefore(
      Connection& c, const std::string& cell, int64_t time) {
    StatusOr<StatementRef> st = c.Prepare(internal::kLastVersionBeforeSql);
    return OneOptionalInt(st, cell, time);
  }

  static StatusOr<std::optional<int64_t>> OneOptionalInt(StatusOr<StatementRef>& st,
                                                       const std::string& cell,
                                                       int64_t value) {
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell, value);
    if (!bound.ok()) return bound;
    StatusOr<bool> row = (*st)->Step();
    if (!row.ok()) return row.status();
    if (!*row) return std::optional<int64_t>();
    return std::optional<int64_t>((*st)->Int64(0));
  }

  const std::string path_;
  SqliteOptions options_;

  std::mutex writer_mu_;
  std::unique_ptr<Connection> writer_;  // guarded by writer_mu_

  std::mutex readers_mu_;
  std::condition_variable readers_cv_;
  std::vector<std::unique_ptr<Connection>> idle_readers_;  // readers_mu_
  int open_readers_ = 0;  // leased + idle; guarded by readers_mu_
};

}  // namespace

StatusOr<std::unique_ptr<Store>> Store::OpenSqlite(const std::string& path,
                                                 const SqliteOptions& options) {
  if (path.empty() || path == ":memory:" || path.rfind("file:", 0) == 0) {
    return InvalidArgumentError("the store needs a database file path, got '" +
                           path + "'");
  }
  if (options.busy_timeout_ms < 0) {
    return InvalidArgumentError("busy_timeout_ms must not be negative");
  }
  ConnectionOptions copts;
  copts.busy_timeout_ms = options.busy_timeout_ms;
  copts.create_if_missing = options.create_if_missing;
  StatusOr<std::unique_ptr<Connection>> writer = Connection::Open(path, copts);
  if (!writer.ok()) return writer.status();
  Status migrated = internal::Migrate((*writer)->raw());
  if (!migrated.ok()) return migrated.Annotated(path);
  return std::unique_ptr<Store>(
      new SqliteStore(path, options, std::move(*writer)));
}

}  // namespace handclasp::db
