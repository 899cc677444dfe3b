// PostgresStore: points (exactly-once AddPoints on request_id, exclusion).
#include "core/resource_names.h"
#include "db/postgres_rows.h"
#include "db/postgres_store.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {
namespace {

// The whole AddPoints in one autocommitted statement (schema 2,
// db/postgres_migrations.cc has the function and its outcomes). Each point
// column is one array parameter: a batch is one statement whatever its size.
constexpr PgQuery kAddPoints{
    "add_points",
    "SELECT o_outcome, o_first, o_count FROM handclasp_add_points($1::text, $2::bigint, "
    "$3::text, $4::bigint, $5::float8[], $6::float8[], $7::float8[], $8::float8[], "
    "$9::float8[], $10::float8[], $11::text[], $12::text[], $13::text, $14::text, $15::bigint, "
    "$16::text, $17::text, $18::text, $19::text)"};
// What the function answers.
enum AddPointsOutcome : int64_t {
  kPointsAdded = 0,
  kNoCell = 1,
  kNoSession = 2,
  kRequestSeen = 3,
  kSessionClosed = 4,
  kSessionFull = 5,
};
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
  const std::string what = SessionName(cell_id, session_id);
  const auto n = static_cast<int64_t>(points.size());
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
  std::vector<PgParam> params = {
      ToPgParam(cell_id),
      ToPgParam(session_id),
      ToPgParam(request_id),
      ToPgParam(kMaxPointsPerSession),
      PgDoubleArray(columns[0]),
      PgDoubleArray(columns[1]),
      PgDoubleArray(columns[2]),
      PgDoubleArray(columns[3]),
      PgDoubleArray(columns[4]),
      PgDoubleArray(columns[5]),
      PgTextArrayOrNulls(raw1),
      PgTextArrayOrNulls(raw2),
      ToPgParam(actor),
      ToPgParam(source),
      PgParam(),  // $15, the time: set per attempt
      ToPgParam(peer),
      ToPgParam(what),
  };
  // The audit details are the function's head || first id || tail, exactly
  // JsonObject's text with the first id in place of the 0.
  JsonObject details = JsonObject().Add("points", n).Add("first_point", int64_t{0});
  std::string head = details.str();
  head.resize(head.size() - 2);  // "0}"
  params.emplace_back(head);
  params.emplace_back(
      details.Add("request_id", request_id).Add("source", source).str().substr(head.size() + 1));
  PointsWrite write;
  write.cell_id = cell_id;
  write.what = what;
  write.params = &params;
  if (Status s = SubmitPoints(&write); !s.ok()) return s;
  const AddPointsOutcome& done = write.result;
  switch (done.outcome) {
    case kPointsAdded: {
      AddPointsResult result;
      result.point_ids.reserve(points.size());
      for (int64_t i = 0; i < n; ++i) result.point_ids.push_back(done.first + i);
      return result;
    }
    case kNoCell:
      return NotFound(CellName(cell_id));
    case kNoSession:
      return NotFound(what);
    case kRequestSeen:
      if (done.count != n) return AddPointsReusedIdError(cell_id, session_id, request_id);
      // The batch and its points never change: a read of them now is what
      // the function saw.
      return Read<AddPointsResult>(what, [&](PgTx& tx) -> StatusOr<AddPointsResult> {
        return ReplayPoints(tx, cell_id, session_id, request_id, points, done.first, done.count);
      });
    case kSessionClosed:
      return SessionClosedForPointsError(cell_id, session_id);
    case kSessionFull:
      return SessionFullError(cell_id, session_id, done.count, points.size());
    default:
      return InternalError(what + ": handclasp_add_points answered " +
                           std::to_string(done.outcome));
  }
}

Status PostgresStore::SubmitPoints(PointsWrite* write) {
  CellQueue* cell = nullptr;
  {
    std::lock_guard<std::mutex> lock(cell_queues_mu_);
    std::unique_ptr<CellQueue>& slot = cell_queues_[write->cell_id];
    if (slot == nullptr) slot = std::make_unique<CellQueue>();
    cell = slot.get();
    ++cell->users;
  }
  Status outcome =
      cell->queue.Submit(write, static_cast<size_t>(options_.max_group_writes),
                         [this](const std::vector<PointsWrite*>& group) { RunPointsGroup(group); });
  {
    // No write of the cell is queued or running once the last user is out
    // (its leader counts as one until it has woken its group), so the entry
    // goes: the map holds only cells being written now.
    std::lock_guard<std::mutex> lock(cell_queues_mu_);
    if (--cell->users == 0) cell_queues_.erase(write->cell_id);
  }
  return outcome;
}

StatusOr<PostgresStore::AddPointsOutcome> PostgresStore::CallAddPoints(PgTx& tx,
                                                                       PointsWrite& write) {
  (*write.params)[14] = ToPgParam(options_.clock_us());
  const pqxx::result r = tx.ExecParams(kAddPoints, *write.params);
  if (r.size() != 1) return InternalError(write.what + ": handclasp_add_points returned no row");
  return AddPointsOutcome{PgInt64(r[0][0]), PgOptionalInt64(r[0][1]).value_or(0),
                          PgOptionalInt64(r[0][2]).value_or(0)};
}

void PostgresStore::RunPointsGroup(const std::vector<PointsWrite*>& group) {
  const auto size = static_cast<int64_t>(group.size());
  group_counters_.Count(size);
  auto alone = [this](PointsWrite& w) {
    StatusOr<AddPointsOutcome> done = Autocommit<AddPointsOutcome>(
        w.what, [&](PgTx& tx) -> StatusOr<AddPointsOutcome> { return CallAddPoints(tx, w); });
    w.outcome = done.status();
    if (done.ok()) w.result = *done;
  };
  if (group.size() == 1) {
    alone(*group.front());
    return;
  }
  // One transaction: the cell's row lock is taken by the first call and held
  // to the one commit and flush. A conflict runs the whole group again (Run).
  StatusOr<std::vector<AddPointsOutcome>> all = Write<std::vector<AddPointsOutcome>>(
      CellName(group.front()->cell_id) + " (" + std::to_string(size) +
          " AddPoints in one transaction)",
      [&](PgTx& tx) -> StatusOr<std::vector<AddPointsOutcome>> {
        std::vector<AddPointsOutcome> outcomes;
        outcomes.reserve(group.size());
        for (PointsWrite* w : group) {
          StatusOr<AddPointsOutcome> o = CallAddPoints(tx, *w);
          if (!o.ok()) return o.status();
          outcomes.push_back(*o);
        }
        return outcomes;
      });
  if (all.ok()) {
    for (size_t i = 0; i < group.size(); ++i) {
      group[i]->outcome = OkStatus();
      group[i]->result = (*all)[i];
    }
    return;
  }
  const StatusCode code = all.status().code();
  if (code == StatusCode::kUnavailable || code == StatusCode::kAborted ||
      code == StatusCode::kDeadlineExceeded) {
    // The database, not a write, failed: nothing was committed, or (a lost
    // COMMIT) the whole group may have been; each write is told so.
    for (PointsWrite* w : group) w->outcome = all.status();
    return;
  }
  // A write the database refused (a value a constraint caught) failed the
  // transaction: each runs alone again, so that only it fails.
  group_counters_.CountTransactions(size);
  for (PointsWrite* w : group) alone(*w);
}

StatusOr<AddPointsResult> PostgresStore::ReplayPoints(PgTx& tx, const std::string& cell,
                                                      int64_t session,
                                                      const std::string& request_id,
                                                      const std::vector<NewPoint>& points,
                                                      int64_t first, int64_t count) {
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
  return result;
}

StatusOr<Page<Point>> PostgresStore::ListPoints(const std::string& cell_id, int64_t session_id,
                                                int page_size, const std::string& page_token) {
  StatusOr<ListPosition> list =
      StartList("points|" + cell_id + "|" + std::to_string(session_id), page_size, page_token, 0);
  if (!list.ok()) return list.status();
  const int64_t after = list->cursor;
  return Read<Page<Point>>(
      SessionName(cell_id, session_id), [&](PgTx& tx) -> StatusOr<Page<Point>> {
        StatusOr<Session> s = PgSelectSession(tx, cell_id, session_id);
        if (!s.ok()) return s.status();
        Page<Point> page;
        for (const pqxx::row& row : tx.Exec(kPgPointList, cell_id, session_id, after,
                                            static_cast<int64_t>(list->page_size) + 1)) {
          if (static_cast<int>(page.items.size()) == list->page_size) {
            page.next_page_token =
                MakePageToken(list->fingerprint, std::to_string(page.items.back().id));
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
