// PostgresStore: cells and sessions.
#include "core/resource_names.h"
#include "db/postgres_rows.h"
#include "db/postgres_store.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {
namespace {

constexpr PgQuery kInsertCell{
    "insert_cell",
    "INSERT INTO cells (" HC_PG_CELL_COLUMNS
    ") VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17)"};
constexpr PgQuery kListCells{
    "list_cells", "SELECT " HC_PG_CELL_COLUMNS " FROM cells WHERE id > $1 ORDER BY id LIMIT $2"};
constexpr PgQuery kNextSession{"next_session",
                               "SELECT coalesce(max(id), 0) + 1 FROM sessions WHERE cell_id = $1"};
constexpr PgQuery kInsertSession{
    "insert_session",
    "INSERT INTO sessions (cell_id, id, state, description, mount1, mount2, tool1_x, tool1_y, "
    "tool1_z, tool2_x, tool2_y, tool2_z, opened_by, open_time) "
    "VALUES ($1, $2, 1, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)"};
constexpr PgQuery kListSessions{"list_sessions", HC_PG_SESSION_SELECT
                                "WHERE s.cell_id = $1 AND s.id < $2 ORDER BY s.id DESC LIMIT $3"};
constexpr PgQuery kCloseSession{"close_session",
                                "UPDATE sessions SET state = 2, close_time = $3, closed_by = $4 "
                                "WHERE cell_id = $1 AND id = $2 AND state = 1"};

}  // namespace

StatusOr<Cell> PostgresStore::CreateCell(const Cell& cell, const std::string& peer) {
  Status valid = CheckNewCell(cell);
  if (!valid.ok()) return valid;
  return Write<Cell>(CellName(cell.id), [&](PgTx& tx) -> StatusOr<Cell> {
    if (PgRequireCell(tx, cell.id).ok()) {
      return AlreadyExistsError(CellName(cell.id) + " already exists");
    }
    const Robot& r1 = cell.robot1;
    const Robot& r2 = cell.robot2;
    const int64_t now = options_.clock_us();
    try {
      // Two servers creating one id: the second waits for the first's
      // commit on the primary key, then fails here.
      tx.Exec(kInsertCell, cell.id, cell.display_name, cell.description, r1.name, r1.model,
              r1.mount, r1.tool_offset_mm[0], r1.tool_offset_mm[1], r1.tool_offset_mm[2], r2.name,
              r2.model, r2.mount, r2.tool_offset_mm[0], r2.tool_offset_mm[1], r2.tool_offset_mm[2],
              cell.created_by, now);
    } catch (const pqxx::unique_violation&) {
      return AlreadyExistsError(CellName(cell.id) + " already exists");
    }
    StatusOr<Cell> created = PgSelectCell(tx, cell.id);
    if (!created.ok()) return created;
    PgAppendAudit(tx, {cell.id, created->create_time_us, cell.created_by, peer, "CreateCell",
                       CellName(cell.id),
                       JsonObject()
                           .Add("robot1_mount", cell.robot1.mount)
                           .Add("robot2_mount", cell.robot2.mount)
                           .str()});
    return created;
  });
}

StatusOr<Cell> PostgresStore::GetCell(const std::string& cell_id) {
  return Read<Cell>(CellName(cell_id), [&](PgTx& tx) { return PgSelectCell(tx, cell_id); });
}

StatusOr<Page<Cell>> PostgresStore::ListCells(int page_size, const std::string& page_token) {
  StatusOr<int> size = EffectivePageSize(page_size);
  if (!size.ok()) return size.status();
  std::string after;
  if (!page_token.empty()) {
    StatusOr<std::string> cursor = ParsePageToken(page_token, "cells");
    if (!cursor.ok()) return cursor.status();
    after = *cursor;
  }
  return Read<Page<Cell>>("listing cells", [&](PgTx& tx) -> StatusOr<Page<Cell>> {
    // cells.id is COLLATE "C": ids order as bytes, as in SQLite.
    const pqxx::result r = tx.Exec(kListCells, after, *size + 1);
    Page<Cell> page;
    for (const pqxx::row& row : r) {
      if (static_cast<int>(page.items.size()) == *size) {
        page.next_page_token = MakePageToken("cells", page.items.back().id);
        break;
      }
      page.items.push_back(PgReadCell(row));
    }
    return page;
  });
}

StatusOr<Session> PostgresStore::CreateSession(const Session& session, const std::string& peer,
                                               const RequestKey& request) {
  Status valid = CheckNewSession(session);
  if (!valid.ok()) return valid;
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  return Write<Session>(CellName(session.cell_id), [&](PgTx& tx) -> StatusOr<Session> {
    StatusOr<Cell> cell = PgLockCell(tx, session.cell_id);
    if (!cell.ok()) return cell.status();
    StatusOr<std::optional<LoggedRequest>> earlier =
        PgFindLoggedRequest(tx, session.cell_id, RequestMethod::kCreateSession, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return PgSelectSession(tx, session.cell_id, (*earlier)->result_key);
    Session s = WithCellSetup(session, *cell);
    const int64_t id = PgInt64(tx.Exec(kNextSession, s.cell_id)[0][0]);
    tx.Exec(kInsertSession, s.cell_id, id, s.description, s.mount1, s.mount2, s.tool_offset1_mm[0],
            s.tool_offset1_mm[1], s.tool_offset1_mm[2], s.tool_offset2_mm[0], s.tool_offset2_mm[1],
            s.tool_offset2_mm[2], s.opened_by, options_.clock_us());
    StatusOr<Session> created = PgSelectSession(tx, s.cell_id, id);
    if (!created.ok()) return created;
    JsonObject details = JsonObject().Add("mount1", s.mount1).Add("mount2", s.mount2);
    AddRequestId(details, request);
    PgAppendAudit(tx, {s.cell_id, created->open_time_us, s.opened_by, peer, "CreateSession",
                       SessionName(s.cell_id, id), details.str()});
    PgLogRequest(tx, s.cell_id, RequestMethod::kCreateSession, request, SessionName(s.cell_id, id),
                 id, created->open_time_us);
    return created;
  });
}

StatusOr<Session> PostgresStore::GetSession(const std::string& cell_id, int64_t session_id) {
  return Read<Session>(SessionName(cell_id, session_id),
                       [&](PgTx& tx) { return PgSelectSession(tx, cell_id, session_id); });
}

StatusOr<Page<Session>> PostgresStore::ListSessions(const std::string& cell_id, int page_size,
                                                    const std::string& page_token) {
  StatusOr<ListPosition> list = StartList("sessions|" + cell_id, page_size, page_token, kMaxInt64);
  if (!list.ok()) return list.status();
  const int64_t before = list->cursor;
  return Read<Page<Session>>(CellName(cell_id), [&](PgTx& tx) -> StatusOr<Page<Session>> {
    Status cell = PgRequireCell(tx, cell_id);
    if (!cell.ok()) return cell;
    Page<Session> page;
    for (const pqxx::row& row : tx.Exec(kListSessions, cell_id, before, list->page_size + 1)) {
      if (static_cast<int>(page.items.size()) == list->page_size) {
        page.next_page_token =
            MakePageToken(list->fingerprint, std::to_string(page.items.back().id));
        break;
      }
      page.items.push_back(PgReadSession(row));
    }
    return page;
  });
}

StatusOr<Session> PostgresStore::CloseSession(const std::string& cell_id, int64_t session_id,
                                              const std::string& actor, const std::string& peer,
                                              const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  return Write<Session>(SessionName(cell_id, session_id), [&](PgTx& tx) -> StatusOr<Session> {
    StatusOr<Cell> cell = PgLockCell(tx, cell_id);
    if (!cell.ok()) return cell.status();
    StatusOr<Session> s = PgSelectSession(tx, cell_id, session_id);
    if (!s.ok()) return s.status();
    // The same content means the same session: a replay returns it as it is.
    StatusOr<std::optional<LoggedRequest>> earlier =
        PgFindLoggedRequest(tx, cell_id, RequestMethod::kCloseSession, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return s;
    if (s->state == SessionState::kClosed) return SessionAlreadyClosedError(cell_id, session_id);
    const pqxx::result closed_rows =
        tx.Exec(kCloseSession, cell_id, session_id, options_.clock_us(), actor);
    if (closed_rows.affected_rows() != 1) {
      return InternalError("closing " + SessionName(cell_id, session_id) + " changed no row");
    }
    StatusOr<Session> closed = PgSelectSession(tx, cell_id, session_id);
    if (!closed.ok()) return closed;
    JsonObject details = JsonObject().Add("points", closed->point_count);
    AddRequestId(details, request);
    PgAppendAudit(tx, {cell_id, closed->close_time_us.value_or(0), actor, peer, "CloseSession",
                       SessionName(cell_id, session_id), details.str()});
    PgLogRequest(tx, cell_id, RequestMethod::kCloseSession, request,
                 SessionName(cell_id, session_id), session_id, closed->close_time_us.value_or(0));
    return closed;
  });
}

}  // namespace handclasp::db::internal
