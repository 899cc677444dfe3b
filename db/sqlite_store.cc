// SqliteStore: opening, connections and the helpers the resource files share.
#include "db/sqlite_store.h"

#include <sqlite3.h>

#include <algorithm>

#include "core/resource_names.h"
#include "db/audit.h"
#include "db/migrations.h"
#include "db/sqlite_queries.h"
#include "db/sqlite_rows.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {

SqliteStore::SqliteStore(std::string path, SqliteOptions options,
                         std::unique_ptr<Connection> writer)
    : path_(std::move(path)), options_(std::move(options)), writer_(std::move(writer)) {
  if (!options_.clock_us) options_.clock_us = SystemClockUs;
  if (options_.max_readers < 1) options_.max_readers = 1;
  if (options_.max_group_writes < 1) options_.max_group_writes = 1;
  checkpointer_ = std::make_unique<WalCheckpointer>(path_, options_.busy_timeout_ms,
                                                    std::max(0, options_.checkpoint_pages));
  checkpointer_->Attach(writer_->raw());
}

std::string SqliteStore::Describe() const {
  return std::string("sqlite ") + sqlite3_libversion() + ", schema " +
         std::to_string(internal::kLatestSchemaVersion) + ", " + path_;
}

Status SqliteStore::Ping() {
  StatusOr<int> one = Read<int>([](Connection& c) -> StatusOr<int> {
    StatusOr<int64_t> v = c.QueryInt("SELECT 1");
    if (!v.ok()) return v.status();
    return static_cast<int>(*v);
  });
  if (!one.ok()) return one.status();
  return OkStatus();
}

// --- group commit (see sqlite_store.h) -----------------------------------------

Status SqliteStore::GroupCommit(SqliteWrite* write) {
  return write_queue_.Submit(write, static_cast<size_t>(options_.max_group_writes),
                             [this](const std::vector<SqliteWrite*>& group) { RunGroup(group); });
}

StatusOr<std::unique_ptr<Connection>> OpenWriter(const std::string& path, int busy_timeout_ms,
                                                 bool create_if_missing) {
  ConnectionOptions copts;
  copts.busy_timeout_ms = busy_timeout_ms;
  copts.create_if_missing = create_if_missing;
  copts.gather_wal_writes = true;  // its commits are the request path
  return Connection::Open(path, copts);
}

Status SqliteStore::EnsureWriter() {
  if (writer_ != nullptr && !writer_->broken()) return OkStatus();
  writer_.reset();
  StatusOr<std::unique_ptr<Connection>> opened =
      OpenWriter(path_, options_.busy_timeout_ms, /*create_if_missing=*/false);
  if (!opened.ok()) return opened.status();
  writer_ = std::move(*opened);
  checkpointer_->Attach(writer_->raw());
  return OkStatus();
}

WriteStats SqliteStore::GetWriteStats() const {
  WriteStats stats;
  group_counters_.Fill(&stats);
  stats.checkpoints = checkpointer_->checkpoints();
  stats.checkpoint_failures = checkpointer_->failures();
  return stats;
}

void SqliteStore::RunGroup(const std::vector<SqliteWrite*>& group) {
  group_counters_.Count(static_cast<int64_t>(group.size()));
  // Every write of the group that has succeeded so far, or not run yet,
  // fails with `s`: its changes are gone with the transaction.
  auto fail_succeeded = [&](const Status& s) {
    for (SqliteWrite* w : group) {
      if (w->outcome.ok()) w->outcome = s;
    }
  };
  if (Status s = EnsureWriter(); !s.ok()) {
    fail_succeeded(s);
    return;
  }
  Connection& c = *writer_;
  StatusOr<Transaction> tx = Transaction::Begin(c, Transaction::Mode::kWrite);
  if (!tx.ok()) {
    fail_succeeded(tx.status());
    return;
  }
  if (group.size() == 1) {  // alone: no savepoint needed
    SqliteWrite& w = *group.front();
    w.outcome = w.run(c);
    if (w.outcome.ok()) w.outcome = tx->Commit();
    return;  // ~Transaction rolls back what was not committed
  }
  bool any_succeeded = false;
  for (size_t i = 0; i < group.size(); ++i) {
    SqliteWrite& w = *group[i];
    if (Status s = c.Exec("SAVEPOINT group_write", "group commit: savepoint"); !s.ok()) {
      for (size_t j = i; j < group.size(); ++j) group[j]->outcome = s;
      break;  // the writes before it still commit
    }
    w.outcome = w.run(c);
    if (w.outcome.ok()) {
      if (Status s = c.Exec("RELEASE group_write", "group commit: release"); !s.ok()) {
        fail_succeeded(s);
        return;
      }
      any_succeeded = true;
      continue;
    }
    // Some errors (SQLITE_FULL, IOERR, NOMEM) make SQLite roll back the whole
    // transaction by itself: the writes before this one are gone too.
    if (sqlite3_get_autocommit(c.raw()) != 0) {
      fail_succeeded(w.outcome);
      return;
    }
    if (Status s = c.Exec("ROLLBACK TO group_write; RELEASE group_write",
                          "group commit: rollback of one write");
        !s.ok()) {
      c.MarkBroken();
      fail_succeeded(s);
      return;
    }
  }
  if (!any_succeeded) return;  // ~Transaction rolls back
  if (Status commit = tx->Commit(); !commit.ok()) fail_succeeded(commit);
}

void SqliteStore::ReturnReader(std::unique_ptr<Connection> connection) {
  std::lock_guard<std::mutex> lock(readers_mu_);
  if (connection != nullptr && !connection->broken()) {
    idle_readers_.push_back(std::move(connection));
  } else {
    --open_readers_;  // a broken one is closed and replaced on demand
  }
  readers_cv_.notify_one();
}

StatusOr<StatementRef> SqliteStore::PreparePointList(Connection& c) {
  return c.Prepare(HC_POINT_SELECT
                   "WHERE p.cell_id = ?1 AND p.session_id = ?2 AND p.id > ?3 "
                   "ORDER BY p.id LIMIT ?4");
}

// The earlier result of this request_id, or nullopt if it is new.
StatusOr<std::optional<AddPointsResult>> SqliteStore::Replay(Connection& c, const std::string& cell,
                                                             int64_t session,
                                                             const std::string& request_id,
                                                             const std::vector<NewPoint>& points) {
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
  const Status different = AddPointsReusedIdError(cell, session, request_id);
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
        have.raw_pose1_json != want.raw_pose1_json || have.raw_pose2_json != want.raw_pose2_json) {
      return different;
    }
    result.point_ids.push_back(have.id);
  }
  Status columns = (*st)->CheckColumns();
  if (!columns.ok()) return columns;
  return std::optional<AddPointsResult>(std::move(result));
}

StatusOr<AddPointsResult> SqliteStore::InsertPoints(
    Connection& c, const std::string& cell, int64_t session, int64_t first,
    const std::string& request_id, const std::vector<NewPoint>& points, const std::string& actor,
    const std::string& source, const std::string& peer) {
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
    Status bound = (*st)->BindAll(cell, session, id, p.p1_mm[0], p.p1_mm[1], p.p1_mm[2], p.p2_mm[0],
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
    Status bound =
        (*req)->BindAll(cell, session, request_id, first, static_cast<int64_t>(points.size()), now);
    if (!bound.ok()) return bound;
    Status run = (*req)->Run();
    if (!run.ok()) {
      return run.Annotated("request_id '" + request_id + "'");
    }
  }
  Status audit = AppendAudit(c, {cell, now, actor, peer, "AddPoints", SessionName(cell, session),
                                 JsonObject()
                                     .Add("points", static_cast<int64_t>(points.size()))
                                     .Add("first_point", first)
                                     .Add("request_id", request_id)
                                     .Add("source", source)
                                     .str()});
  if (!audit.ok()) return audit;
  return result;
}

Status SqliteStore::RequirePoints(Connection& c, const std::string& cell, int64_t session,
                                  const std::string& ids_json) {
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
    return PointNotInSessionError(cell, session, (*st)->Int64(0));
  }
  return OkStatus();
}

}  // namespace handclasp::db::internal

namespace handclasp::db {

StatusOr<std::unique_ptr<Store>> Store::OpenSqlite(const std::string& path,
                                                   const SqliteOptions& options) {
  if (path.empty() || path == ":memory:" || path.rfind("file:", 0) == 0) {
    return InvalidArgumentError("the store needs a database file path, got '" + path + "'");
  }
  if (options.busy_timeout_ms < 0) {
    return InvalidArgumentError("busy_timeout_ms must not be negative");
  }
  StatusOr<std::unique_ptr<internal::Connection>> writer =
      internal::OpenWriter(path, options.busy_timeout_ms, options.create_if_missing);
  if (!writer.ok()) return writer.status();
  Status migrated = internal::Migrate((*writer)->raw());
  if (!migrated.ok()) return migrated.Annotated(path);
  return std::unique_ptr<Store>(new internal::SqliteStore(path, options, std::move(*writer)));
}

}  // namespace handclasp::db
