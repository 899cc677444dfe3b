// The SQLite engine behind db::Store (the class; its methods are defined in
// sqlite_store.cc and in one sqlite_<resource>.cc per resource group).
//
// Connections: one writer connection, used only by the leader of the group
// commit below, so by one thread at a time (SQLite has one writer at a time
// anyway, and this process's writers never spin on the busy handler), and a
// pool of reader connections (WAL lets them read beside the writer).
//
// Group commit: concurrent writes share one transaction and one fsync. A
// write queues itself; the first writer to find no commit under way becomes
// the leader, takes everything queued (up to SqliteOptions::max_group_writes, a
// bound on the work one COMMIT waits for), runs each in
// its own SAVEPOINT (a write that fails rolls back alone and gets its own
// error), commits once, and only then wakes every writer of the group with
// its outcome. Nothing is answered before its COMMIT returned, and a COMMIT
// that fails fails every write of the group: a group is whole or absent.
// While one group commits, the next one queues up, so the batch size follows
// the load (1 when writes come one at a time; the queue is write_group.h). A
// connection is leased to one thread for a whole transaction, so statements
// are never shared across threads; each connection caches its prepared
// statements. WAL checkpoints run on a thread
// of their own (sqlite_checkpointer.h), never inside a COMMIT.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"
#include "db/sqlite_checkpointer.h"
#include "db/sqlite_connection.h"
#include "db/sqlite_queries.h"
#include "db/store.h"
#include "db/write_group.h"

namespace handclasp::db::internal {

// The store's writer connection, at its first open and when a broken one is
// replaced: WAL writes gathered (sqlite_wal_buffer.h), synchronous=FULL.
StatusOr<std::unique_ptr<Connection>> OpenWriter(const std::string& path, int busy_timeout_ms,
                                                 bool create_if_missing);

class SqliteStore final : public Store {
 public:
  SqliteStore(std::string path, SqliteOptions options, std::unique_ptr<Connection> writer);

  std::string Describe() const override;

  Status Ping() override;
  WriteStats GetWriteStats() const override;
  // --- cells ---------------------------------------------------------------

  StatusOr<Cell> CreateCell(const Cell& cell, const std::string& peer) override;

  StatusOr<Cell> GetCell(const std::string& cell_id) override;

  StatusOr<Page<Cell>> ListCells(int page_size, const std::string& page_token) override;
  // --- sessions ------------------------------------------------------------

  StatusOr<Session> CreateSession(const Session& session, const std::string& peer,
                                  const RequestKey& request) override;

  StatusOr<Session> GetSession(const std::string& cell_id, int64_t session_id) override;

  StatusOr<Page<Session>> ListSessions(const std::string& cell_id, int page_size,
                                       const std::string& page_token) override;

  StatusOr<Session> CloseSession(const std::string& cell_id, int64_t session_id,
                                 const std::string& actor, const std::string& peer,
                                 const RequestKey& request) override;
  // --- points --------------------------------------------------------------

  StatusOr<AddPointsResult> AddPoints(const std::string& cell_id, int64_t session_id,
                                      const std::string& request_id,
                                      const std::vector<NewPoint>& points, const std::string& actor,
                                      const std::string& source, const std::string& peer) override;

  StatusOr<Page<Point>> ListPoints(const std::string& cell_id, int64_t session_id, int page_size,
                                   const std::string& page_token) override;

  StatusOr<std::vector<Point>> GetAllPoints(const std::string& cell_id,
                                            int64_t session_id) override;

  StatusOr<Point> ExcludePoint(const std::string& cell_id, int64_t session_id, int64_t point_id,
                               const std::string& reason, const std::string& actor,
                               const std::string& peer, const RequestKey& request) override;
  // --- calibrations --------------------------------------------------------

  StatusOr<Calibration> InsertCalibration(const Calibration& record, const std::string& peer,
                                          const RequestKey& request) override;

  StatusOr<Calibration> GetCalibration(const std::string& cell_id, int64_t version) override;

  StatusOr<ActiveCalibration> GetActiveCalibration(const std::string& cell_id,
                                                   std::optional<int64_t> at_time_us) override;

  StatusOr<Page<Calibration>> ListCalibrations(const std::string& cell_id,
                                               const CalibrationFilter& filter, int page_size,
                                               const std::string& page_token) override;

  StatusOr<ActivationEvent> Activate(const std::string& cell_id, int64_t version,
                                     const std::string& actor, const std::string& reason,
                                     const std::string& peer, const RequestKey& request) override;

  StatusOr<Rejection> Reject(const std::string& cell_id, int64_t version, const std::string& actor,
                             const std::string& reason, const std::string& peer,
                             const RequestKey& request) override;

  StatusOr<std::vector<ActivationEvent>> ListActivations(const std::string& cell_id,
                                                         int64_t after_seq, int limit) override;
  // --- audit ---------------------------------------------------------------

  StatusOr<Page<AuditEvent>> ListAuditEvents(const std::string& cell_id, int page_size,
                                             const std::string& page_token) override;
  // --- request log -----------------------------------------------------------

  StatusOr<std::optional<LoggedRequest>> FindRequest(const std::string& cell_id,
                                                     RequestMethod method,
                                                     const RequestKey& request) override;

 private:
  // --- transactions on leased connections ----------------------------------

  // Runs body(connection) in a read transaction on a pooled reader.
  template <typename T, typename Body>
  StatusOr<T> Read(Body&& body) {
    std::unique_ptr<Connection> connection;
    {
      std::unique_lock<std::mutex> lock(readers_mu_);
      readers_cv_.wait(
          lock, [&] { return !idle_readers_.empty() || open_readers_ < options_.max_readers; });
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
      StatusOr<std::unique_ptr<Connection>> opened = Connection::Open(path_, copts);
      if (!opened.ok()) {
        ReturnReader(nullptr);
        return opened.status();
      }
      connection = std::move(*opened);
    }
    StatusOr<T> result = RunInTransaction<T>(*connection, Transaction::Mode::kRead, body);
    ReturnReader(std::move(connection));
    return result;
  }

  void ReturnReader(std::unique_ptr<Connection> connection);

  // Runs body(connection) on the writer inside a BEGIN IMMEDIATE
  // transaction that it may share with other writes (group commit, above);
  // returns once that transaction committed or failed.
  template <typename T, typename Body>
  StatusOr<T> Write(Body&& body) {
    std::optional<StatusOr<T>> result;
    SqliteWrite write;
    write.run = [&](Connection& c) -> Status {
      result.emplace(body(c));
      return result->ok() ? OkStatus() : result->status();
    };
    if (Status s = GroupCommit(&write); !s.ok()) return s;
    return std::move(*result);
  }

  // One write of a group commit (write_group.h).
  struct SqliteWrite : PendingWrite {
    std::function<Status(Connection&)> run;  // the write's body
  };
  // Queues `write` and returns its outcome once its group is done.
  Status GroupCommit(SqliteWrite* write);
  // The leader's part: one transaction for `group` on the writer.
  void RunGroup(const std::vector<SqliteWrite*>& group);
  // The writer connection, opened again if it is missing or broken.
  Status EnsureWriter();

  template <typename T, typename Body>
  static StatusOr<T> RunInTransaction(Connection& connection, Transaction::Mode mode, Body& body) {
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
  static StatusOr<Page<T>> CollectPage(internal::Statement& st, int size, Page<T>* page,
                                       ReadRow&& read_row, TokenOf&& token_of) {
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

  static StatusOr<StatementRef> PreparePointList(Connection& c);

  // The earlier result of this request_id, or nullopt if it is new.
  static StatusOr<std::optional<AddPointsResult>> Replay(Connection& c, const std::string& cell,
                                                         int64_t session,
                                                         const std::string& request_id,
                                                         const std::vector<NewPoint>& points);

  // Inserts `points` as ids first, first + 1, ...: first is the session's
  // point count + 1, read by the caller with the session in this transaction.
  StatusOr<AddPointsResult> InsertPoints(Connection& c, const std::string& cell, int64_t session,
                                         int64_t first, const std::string& request_id,
                                         const std::vector<NewPoint>& points,
                                         const std::string& actor, const std::string& source,
                                         const std::string& peer);

  static Status RequirePoints(Connection& c, const std::string& cell, int64_t session,
                              const std::string& ids_json);

  static StatusOr<std::optional<int64_t>> FirstVersionAtOrAfter(Connection& c,
                                                                const std::string& cell,
                                                                int64_t time) {
    StatusOr<StatementRef> st = c.Prepare(internal::kFirstVersionAtOrAfterSql);
    return OneOptionalInt(st, cell, time);
  }

  static StatusOr<std::optional<int64_t>> LastVersionBefore(Connection& c, const std::string& cell,
                                                            int64_t time) {
    StatusOr<StatementRef> st = c.Prepare(internal::kLastVersionBeforeSql);
    return OneOptionalInt(st, cell, time);
  }

  static StatusOr<std::optional<int64_t>> OneOptionalInt(StatusOr<StatementRef>& st,
                                                         const std::string& cell, int64_t value) {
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

  // Declared before writer_, so that it outlives the writer's WAL hook.
  std::unique_ptr<WalCheckpointer> checkpointer_;
  // Used by the group's leader only (write_queue_ makes it one at a time).
  std::unique_ptr<Connection> writer_;

  WriteQueue<SqliteWrite> write_queue_;
  GroupCounters group_counters_;  // GetWriteStats

  std::mutex readers_mu_;
  std::condition_variable readers_cv_;
  std::vector<std::unique_ptr<Connection>> idle_readers_;  // readers_mu_
  int open_readers_ = 0;                                   // leased + idle; guarded by readers_mu_
};

}  // namespace handclasp::db::internal
