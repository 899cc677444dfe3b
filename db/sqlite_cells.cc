// SqliteStore: cells and sessions.
#include "core/resource_names.h"
#include "db/audit.h"
#include "db/request_log.h"
#include "db/sqlite_queries.h"
#include "db/sqlite_rows.h"
#include "db/sqlite_store.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {

StatusOr<Cell> SqliteStore::CreateCell(const Cell& cell, const std::string& peer) {
  Status valid = CheckNewCell(cell);
  if (!valid.ok()) return valid;
  return Write<Cell>([&](Connection& c) -> StatusOr<Cell> {
    StatusOr<bool> exists = CellExists(c, cell.id);
    if (!exists.ok()) return exists.status();
    if (*exists) {
      return AlreadyExistsError(CellName(cell.id) + " already exists");
    }
    StatusOr<StatementRef> st =
        c.Prepare("INSERT INTO cells (" HC_CELL_COLUMNS
                  ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, "
                  "?14, ?15, ?16, ?17)");
    if (!st.ok()) return st.status();
    const Robot& r1 = cell.robot1;
    const Robot& r2 = cell.robot2;
    Status bound =
        (*st)->BindAll(cell.id, cell.display_name, cell.description, r1.name, r1.model, r1.mount,
                       r1.tool_offset_mm[0], r1.tool_offset_mm[1], r1.tool_offset_mm[2], r2.name,
                       r2.model, r2.mount, r2.tool_offset_mm[0], r2.tool_offset_mm[1],
                       r2.tool_offset_mm[2], cell.created_by, options_.clock_us());
    if (!bound.ok()) return bound;
    Status run = (*st)->Run();
    if (!run.ok()) return run.Annotated(CellName(cell.id));
    StatusOr<Cell> created = SelectCell(c, cell.id);
    if (!created.ok()) return created;
    Status audit = AppendAudit(c, {cell.id, created->create_time_us, cell.created_by, peer,
                                   "CreateCell", CellName(cell.id),
                                   JsonObject()
                                       .Add("robot1_mount", cell.robot1.mount)
                                       .Add("robot2_mount", cell.robot2.mount)
                                       .str()});
    if (!audit.ok()) return audit;
    return created;
  });
}

StatusOr<Cell> SqliteStore::GetCell(const std::string& cell_id) {
  return Read<Cell>([&](Connection& c) -> StatusOr<Cell> { return SelectCell(c, cell_id); });
}

StatusOr<Page<Cell>> SqliteStore::ListCells(int page_size, const std::string& page_token) {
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
        c.Prepare("SELECT " HC_CELL_COLUMNS " FROM cells WHERE id > ?1 ORDER BY id LIMIT ?2");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(after, *size + 1);
    if (!bound.ok()) return bound;
    Page<Cell> page;
    return CollectPage<Cell>(
        **st, *size, &page, [](internal::Statement& s) -> StatusOr<Cell> { return ReadCell(s); },
        [](const Cell& last) { return MakePageToken("cells", last.id); });
  });
}

StatusOr<Session> SqliteStore::CreateSession(const Session& session, const std::string& peer,
                                             const RequestKey& request) {
  Status valid = CheckNewSession(session);
  if (!valid.ok()) return valid;
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  return Write<Session>([&](Connection& c) -> StatusOr<Session> {
    StatusOr<Cell> cell = SelectCell(c, session.cell_id);
    if (!cell.ok()) return cell.status();
    StatusOr<std::optional<LoggedRequest>> earlier =
        FindLoggedRequest(c, session.cell_id, RequestMethod::kCreateSession, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return SelectSession(c, session.cell_id, (*earlier)->result_key);
    Session s = WithCellSetup(session, *cell);
    StatusOr<StatementRef> next =
        c.Prepare("SELECT coalesce(max(id), 0) + 1 FROM sessions WHERE cell_id = ?1");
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
    bound = (*st)->BindAll(s.cell_id, id, s.description, s.mount1, s.mount2, s.tool_offset1_mm[0],
                           s.tool_offset1_mm[1], s.tool_offset1_mm[2], s.tool_offset2_mm[0],
                           s.tool_offset2_mm[1], s.tool_offset2_mm[2], s.opened_by,
                           options_.clock_us());
    if (!bound.ok()) return bound;
    Status run = (*st)->Run();
    if (!run.ok()) return run.Annotated(SessionName(s.cell_id, id));
    StatusOr<Session> created = SelectSession(c, s.cell_id, id);
    if (!created.ok()) return created;
    JsonObject details = JsonObject().Add("mount1", s.mount1).Add("mount2", s.mount2);
    AddRequestId(details, request);
    Status audit = AppendAudit(c, {s.cell_id, created->open_time_us, s.opened_by, peer,
                                   "CreateSession", SessionName(s.cell_id, id), details.str()});
    if (!audit.ok()) return audit;
    Status logged = LogRequest(c, s.cell_id, RequestMethod::kCreateSession, request,
                               SessionName(s.cell_id, id), id, created->open_time_us);
    if (!logged.ok()) return logged;
    return created;
  });
}

StatusOr<Session> SqliteStore::GetSession(const std::string& cell_id, int64_t session_id) {
  return Read<Session>(
      [&](Connection& c) -> StatusOr<Session> { return SelectSession(c, cell_id, session_id); });
}

StatusOr<Page<Session>> SqliteStore::ListSessions(const std::string& cell_id, int page_size,
                                                  const std::string& page_token) {
  StatusOr<ListPosition> list = StartList("sessions|" + cell_id, page_size, page_token, kMaxInt64);
  if (!list.ok()) return list.status();
  const int64_t before = list->cursor;
  return Read<Page<Session>>([&](Connection& c) -> StatusOr<Page<Session>> {
    Status cell = RequireCell(c, cell_id);
    if (!cell.ok()) return cell;
    StatusOr<StatementRef> st = c.Prepare(HC_SESSION_SELECT
                                          "WHERE s.cell_id = ?1 AND s.id < ?2 "
                                          "ORDER BY s.id DESC LIMIT ?3");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell_id, before, list->page_size + 1);
    if (!bound.ok()) return bound;
    Page<Session> page;
    return CollectPage<Session>(
        **st, list->page_size, &page,
        [](internal::Statement& s) -> StatusOr<Session> { return ReadSession(s); },
        [&](const Session& last) {
          return MakePageToken(list->fingerprint, std::to_string(last.id));
        });
  });
}

StatusOr<Session> SqliteStore::CloseSession(const std::string& cell_id, int64_t session_id,
                                            const std::string& actor, const std::string& peer,
                                            const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  return Write<Session>([&](Connection& c) -> StatusOr<Session> {
    StatusOr<Session> s = SelectSession(c, cell_id, session_id);
    if (!s.ok()) return s.status();
    // The same content means the same session: a replay returns it as it is.
    StatusOr<std::optional<LoggedRequest>> earlier =
        FindLoggedRequest(c, cell_id, RequestMethod::kCloseSession, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return s;
    if (s->state == SessionState::kClosed) {
      return SessionAlreadyClosedError(cell_id, session_id);
    }
    StatusOr<StatementRef> st = c.Prepare(
        "UPDATE sessions SET state = 2, close_time = ?3, closed_by = ?4 "
        "WHERE cell_id = ?1 AND id = ?2 AND state = 1");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell_id, session_id, options_.clock_us(), actor);
    if (!bound.ok()) return bound;
    Status run = (*st)->Run();
    if (!run.ok()) {
      return run.Annotated(SessionName(cell_id, session_id));
    }
    if (sqlite3_changes(c.raw()) != 1) {
      return Status(StatusCode::kInternal,
                    "closing " + SessionName(cell_id, session_id) + " changed no row");
    }
    StatusOr<Session> closed = SelectSession(c, cell_id, session_id);
    if (!closed.ok()) return closed;
    JsonObject details = JsonObject().Add("points", closed->point_count);
    AddRequestId(details, request);
    Status audit =
        AppendAudit(c, {cell_id, closed->close_time_us.value_or(0), actor, peer, "CloseSession",
                        SessionName(cell_id, session_id), details.str()});
    if (!audit.ok()) return audit;
    Status logged =
        LogRequest(c, cell_id, RequestMethod::kCloseSession, request,
                   SessionName(cell_id, session_id), session_id, closed->close_time_us.value_or(0));
    if (!logged.ok()) return logged;
    return closed;
  });
}

}  // namespace handclasp::db::internal
