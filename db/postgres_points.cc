// PostgresStore: points (exactly-once AddPoints on request_id, exclusion).
#include "core/resource_names.h"
#include "db/postgres_rows.h"
#include "db/postgres_store.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {
namespace {

constexpr PgQuery kFindPointRequest{"find_point_request",
                                    "SELECT first_point_id, point_count FROM point_requests "
                                    "WHERE cell_id = $1 AND session_id = $2 AND request_id = $3"};
constexpr PgQuery kNextPoint{
    "next_point",
    "SELECT coalesce(max(id), 0) + 1 FROM points WHERE cell_id = $1 AND session_id = $2"};
// A whole batch in one statement: each column is one array parameter, and
// row k (from 1) of the unnest becomes point id $3 + k - 1.
constexpr PgQuery kInsertPoints{
    "insert_points",
    "INSERT INTO points (cell_id, session_id, id, p1_x, p1_y, p1_z, p2_x, p2_y, p2_z, raw_pose1, "
    "raw_pose2, request_id, actor, source, create_time) "
    "SELECT $1, $2, $3::bigint + t.k - 1, t.p1x, t.p1y, t.p1z, t.p2x, t.p2y, t.p2z, t.r1, t.r2, "
    "$12, $13, $14, $15 "
    "FROM unnest($4::float8[], $5::float8[], $6::float8[], $7::float8[], $8::float8[], "
    "$9::float8[], $10::text[], $11::text[]) WITH ORDINALITY "
    "AS t(p1x, p1y, p1z, p2x, p2y, p2z, r1, r2, k)"};
constexpr PgQuery kInsertPointRequest{
    "insert_point_request",
    "INSERT INTO point_requests (cell_id, session_id, request_id, first_point_id, point_count, "
    "create_time) VALUES ($1, $2, $3, $4, $5, $6)"};
constexpr PgQuery kInsertExclusion{
    "insert_exclusion",
    "INSERT INTO point_exclusions (cell_id, session_id, point_id, reason, actor, exclusion_time) "
    "VALUES ($1, $2, $3, $4, $5, $6)"};

}  // namespace

StatusOr<AddPointsResult> PostgresStore::AddPoints(const std::string& cell_id, int64_t session_id,
                                                   const std::string& request_id,
                                                   const std::vector<NewPoint>& points,
                                                   const std::string& actor,
                                                   const std::string& source,
                                                   const std::string& peer) {
  Status batch = CheckPointBatch(request_id, points);
  if (!batch.ok()) return batch;
  for (size_t i = 0; i < points.size(); ++i) {
    const std::string at = "points[" + std::to_string(i) + "].";
    Status json = CheckJsonField(points[i].raw_pose1_json, at + "raw_pose1_json");
    if (json.ok()) json = CheckJsonField(points[i].raw_pose2_json, at + "raw_pose2_json");
    if (!json.ok()) return json;
  }
  return Write<AddPointsResult>(
      SessionName(cell_id, session_id), [&](PgTx& tx) -> StatusOr<AddPointsResult> {
        StatusOr<Cell> cell = PgLockCell(tx, cell_id);
        if (!cell.ok()) return cell.status();
        StatusOr<Session> s = PgSelectSession(tx, cell_id, session_id);
        if (!s.ok()) return s.status();
        if (!request_id.empty()) {
          StatusOr<std::optional<AddPointsResult>> replay =
              ReplayPoints(tx, cell_id, session_id, request_id, points);
          if (!replay.ok()) return replay.status();
          if (replay->has_value()) return std::move(**replay);
        }
        if (s->state != SessionState::kOpen)
          return SessionClosedForPointsError(cell_id, session_id);
        if (s->point_count + static_cast<int64_t>(points.size()) > kMaxPointsPerSession) {
          return SessionFullError(cell_id, session_id, s->point_count, points.size());
        }
        return InsertPoints(tx, cell_id, session_id, request_id, points, actor, source, peer);
      });
}

StatusOr<std::optional<AddPointsResult>> PostgresStore::ReplayPoints(
    PgTx& tx, const std::string& cell, int64_t session, const std::string& request_id,
    const std::vector<NewPoint>& points) {
  const pqxx::result found = tx.Exec(kFindPointRequest, cell, session, request_id);
  if (found.empty()) return std::optional<AddPointsResult>();
  const int64_t first = PgInt64(found[0][0]);
  const int64_t count = PgInt64(found[0][1]);
  if (count != static_cast<int64_t>(points.size())) {
    return AddPointsReusedIdError(cell, session, request_id);
  }
  const pqxx::result stored = tx.Exec(kPgPointList, cell, session, first - 1, count);
  if (static_cast<int64_t>(stored.size()) != count) {
    return DataLossError("points of request_id '" + request_id + "' in " +
                         SessionName(cell, session) + " are missing");
  }
  AddPointsResult result;
  result.replayed = true;
  for (size_t i = 0; i < points.size(); ++i) {
    const Point have = PgReadPoint(stored[static_cast<pqxx::result::size_type>(i)]);
    const NewPoint& want = points[i];
    if (have.p1_mm != want.p1_mm || have.p2_mm != want.p2_mm ||
        have.raw_pose1_json != want.raw_pose1_json || have.raw_pose2_json != want.raw_pose2_json) {
      return AddPointsReusedIdError(cell, session, request_id);
    }
    result.point_ids.push_back(have.id);
  }
  return std::optional<AddPointsResult>(std::move(result));
}

StatusOr<AddPointsResult> PostgresStore::InsertPoints(
    PgTx& tx, const std::string& cell, int64_t session, const std::string& request_id,
    const std::vector<NewPoint>& points, const std::string& actor, const std::string& source,
    const std::string& peer) {
  const int64_t first = PgInt64(tx.Exec(kNextPoint, cell, session)[0][0]);
  const int64_t now = options_.clock_us();
  std::vector<std::vector<double>> columns(6);
  std::vector<const std::string*> raw1;
  std::vector<const std::string*> raw2;
  for (auto& column : columns) column.reserve(points.size());
  raw1.reserve(points.size());
  raw2.reserve(points.size());
  for (const NewPoint& p : points) {
    for (int k = 0; k < 3; ++k) {
      columns[k].push_back(p.p1_mm[k]);
      columns[3 + k].push_back(p.p2_mm[k]);
    }
    raw1.push_back(&p.raw_pose1_json);
    raw2.push_back(&p.raw_pose2_json);
  }
  tx.Exec(kInsertPoints, cell, session, first, PgDoubleArray(columns[0]), PgDoubleArray(columns[1]),
          PgDoubleArray(columns[2]), PgDoubleArray(columns[3]), PgDoubleArray(columns[4]),
          PgDoubleArray(columns[5]), PgTextArrayOrNulls(raw1), PgTextArrayOrNulls(raw2), request_id,
          actor, source, now);
  AddPointsResult result;
  result.point_ids.reserve(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    result.point_ids.push_back(first + static_cast<int64_t>(i));
  }
  if (!request_id.empty()) {
    tx.Exec(kInsertPointRequest, cell, session, request_id, first,
            static_cast<int64_t>(points.size()), now);
  }
  PgAppendAudit(tx, {cell, now, actor, peer, "AddPoints", SessionName(cell, session),
                     JsonObject()
                         .Add("points", static_cast<int64_t>(points.size()))
                         .Add("first_point", first)
                         .Add("request_id", request_id)
                         .Add("source", source)
                         .str()});
  return result;
}

StatusOr<Page<Point>> PostgresStore::ListPoints(const std::string& cell_id, int64_t session_id,
                                                int page_size, const std::string& page_token) {
  StatusOr<int> size = EffectivePageSize(page_size);
  if (!size.ok()) return size.status();
  const std::string fingerprint = "points|" + cell_id + "|" + std::to_string(session_id);
  int64_t after = 0;
  if (!page_token.empty()) {
    StatusOr<int64_t> cursor = ParseIntCursor(page_token, fingerprint);
    if (!cursor.ok()) return cursor.status();
    after = *cursor;
  }
  return Read<Page<Point>>(
      SessionName(cell_id, session_id), [&](PgTx& tx) -> StatusOr<Page<Point>> {
        StatusOr<Session> s = PgSelectSession(tx, cell_id, session_id);
        if (!s.ok()) return s.status();
        Page<Point> page;
        for (const pqxx::row& row :
             tx.Exec(kPgPointList, cell_id, session_id, after, static_cast<int64_t>(*size) + 1)) {
          if (static_cast<int>(page.items.size()) == *size) {
            page.next_page_token = MakePageToken(fingerprint, std::to_string(page.items.back().id));
            break;
          }
          page.items.push_back(PgReadPoint(row));
        }
        return page;
      });
}

StatusOr<std::vector<Point>> PostgresStore::GetAllPoints(const std::string& cell_id,
                                                         int64_t session_id) {
  return Read<std::vector<Point>>(
      SessionName(cell_id, session_id), [&](PgTx& tx) -> StatusOr<std::vector<Point>> {
        StatusOr<Session> s = PgSelectSession(tx, cell_id, session_id);
        if (!s.ok()) return s.status();
        const pqxx::result r =
            tx.Exec(kPgPointList, cell_id, session_id, int64_t{0}, std::optional<int64_t>());
        std::vector<Point> points;
        points.reserve(r.size());
        for (const pqxx::row& row : r) points.push_back(PgReadPoint(row));
        return points;
      });
}

StatusOr<Point> PostgresStore::ExcludePoint(const std::string& cell_id, int64_t session_id,
                                            int64_t point_id, const std::string& reason,
                                            const std::string& actor, const std::string& peer,
                                            const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  const std::string name = PointName(cell_id, session_id, point_id);
  return Write<Point>(name, [&](PgTx& tx) -> StatusOr<Point> {
    StatusOr<Cell> cell = PgLockCell(tx, cell_id);
    if (!cell.ok()) return cell.status();
    StatusOr<Point> p = PgSelectPoint(tx, cell_id, session_id, point_id);
    if (!p.ok()) return p.status();
    // The same content means the same point: a replay returns it as it is.
    StatusOr<std::optional<LoggedRequest>> earlier =
        PgFindLoggedRequest(tx, cell_id, RequestMethod::kExcludePoint, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return p;
    if (p->excluded) return PointAlreadyExcludedError(cell_id, session_id, point_id);
    tx.Exec(kInsertExclusion, cell_id, session_id, point_id, reason, actor, options_.clock_us());
    StatusOr<Point> excluded = PgSelectPoint(tx, cell_id, session_id, point_id);
    if (!excluded.ok()) return excluded;
    JsonObject details = JsonObject().Add("reason", reason);
    AddRequestId(details, request);
    PgAppendAudit(tx, {cell_id, excluded->exclusion_time_us, actor, peer, "ExcludePoint", name,
                       details.str()});
    PgLogRequest(tx, cell_id, RequestMethod::kExcludePoint, request, name, point_id,
                 excluded->exclusion_time_us);
    return excluded;
  });
}

}  // namespace handclasp::db::internal
