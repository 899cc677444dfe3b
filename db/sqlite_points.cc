// SqliteStore: points (exactly-once AddPoints on request_id, exclusion).
#include "core/resource_names.h"
#include "db/audit.h"
#include "db/request_log.h"
#include "db/sqlite_queries.h"
#include "db/sqlite_rows.h"
#include "db/sqlite_store.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {

StatusOr<AddPointsResult> SqliteStore::AddPoints(const std::string& cell_id, int64_t session_id,
                                                 const std::string& request_id,
                                                 const std::vector<NewPoint>& points,
                                                 const std::string& actor,
                                                 const std::string& source,
                                                 const std::string& peer) {
  Status batch = CheckPointBatch(request_id, points);
  if (!batch.ok()) return batch;
  return Write<AddPointsResult>([&](Connection& c) -> StatusOr<AddPointsResult> {
    StatusOr<Session> s = SelectSession(c, cell_id, session_id);
    if (!s.ok()) return s.status();
    if (!request_id.empty()) {
      StatusOr<std::optional<AddPointsResult>> replay =
          Replay(c, cell_id, session_id, request_id, points);
      if (!replay.ok()) return replay.status();
      if (replay->has_value()) return std::move(**replay);
    }
    if (s->state != SessionState::kOpen) {
      return SessionClosedForPointsError(cell_id, session_id);
    }
    if (s->point_count + static_cast<int64_t>(points.size()) > kMaxPointsPerSession) {
      return SessionFullError(cell_id, session_id, s->point_count, points.size());
    }
    // The session's point count is its highest id (HC_SESSION_SELECT).
    return InsertPoints(c, cell_id, session_id, s->point_count + 1, request_id, points, actor,
                        source, peer);
  });
}

StatusOr<Page<Point>> SqliteStore::ListPoints(const std::string& cell_id, int64_t session_id,
                                              int page_size, const std::string& page_token) {
  StatusOr<ListPosition> list =
      StartList("points|" + cell_id + "|" + std::to_string(session_id), page_size, page_token, 0);
  if (!list.ok()) return list.status();
  const int64_t after = list->cursor;
  return Read<Page<Point>>([&](Connection& c) -> StatusOr<Page<Point>> {
    StatusOr<Session> s = SelectSession(c, cell_id, session_id);
    if (!s.ok()) return s.status();
    StatusOr<StatementRef> st = PreparePointList(c);
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell_id, session_id, after, list->page_size + 1);
    if (!bound.ok()) return bound;
    Page<Point> page;
    return CollectPage<Point>(
        **st, list->page_size, &page,
        [](internal::Statement& r) -> StatusOr<Point> { return ReadPoint(r); },
        [&](const Point& last) {
          return MakePageToken(list->fingerprint, std::to_string(last.id));
        });
  });
}

StatusOr<std::vector<Point>> SqliteStore::GetAllPoints(const std::string& cell_id,
                                                       int64_t session_id) {
  return Read<std::vector<Point>>([&](Connection& c) -> StatusOr<std::vector<Point>> {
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

StatusOr<Point> SqliteStore::ExcludePoint(const std::string& cell_id, int64_t session_id,
                                          int64_t point_id, const std::string& reason,
                                          const std::string& actor, const std::string& peer,
                                          const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  return Write<Point>([&](Connection& c) -> StatusOr<Point> {
    StatusOr<Point> p = SelectPoint(c, cell_id, session_id, point_id);
    if (!p.ok()) return p.status();
    // The same content means the same point: a replay returns it as it is.
    StatusOr<std::optional<LoggedRequest>> earlier =
        FindLoggedRequest(c, cell_id, RequestMethod::kExcludePoint, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return p;
    if (p->excluded) {
      return PointAlreadyExcludedError(cell_id, session_id, point_id);
    }
    StatusOr<StatementRef> st = c.Prepare(
        "INSERT INTO point_exclusions (cell_id, session_id, point_id, "
        "reason, actor, exclusion_time) VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
    if (!st.ok()) return st.status();
    Status bound =
        (*st)->BindAll(cell_id, session_id, point_id, reason, actor, options_.clock_us());
    if (!bound.ok()) return bound;
    Status run = (*st)->Run();
    if (!run.ok()) {
      return run.Annotated(PointName(cell_id, session_id, point_id));
    }
    StatusOr<Point> excluded = SelectPoint(c, cell_id, session_id, point_id);
    if (!excluded.ok()) return excluded;
    JsonObject details = JsonObject().Add("reason", reason);
    AddRequestId(details, request);
    Status audit =
        AppendAudit(c, {cell_id, excluded->exclusion_time_us, actor, peer, "ExcludePoint",
                        PointName(cell_id, session_id, point_id), details.str()});
    if (!audit.ok()) return audit;
    Status logged =
        LogRequest(c, cell_id, RequestMethod::kExcludePoint, request,
                   PointName(cell_id, session_id, point_id), point_id, excluded->exclusion_time_us);
    if (!logged.ok()) return logged;
    return excluded;
  });
}

}  // namespace handclasp::db::internal
