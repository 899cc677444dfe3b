// The PostgreSQL engine behind db::Store (the class; its methods are defined
// in postgres_store.cc and in one postgres_<resource>.cc per resource group,
// as the SQLite engine splits them).
//
// Several handclaspd may share one database. Every function is one
// transaction on a connection leased from the pool (postgres_pool.h) for
// exactly that transaction:
// - writes run in READ COMMITTED and first lock their cell's row
//   (`SELECT ... FROM cells WHERE id = $1 FOR UPDATE`; CreateCell inserts it
//   and maps unique_violation to ALREADY_EXISTS), so writes to one cell run
//   one at a time across all servers: `max + 1` numbering is gapless and a
//   request-log lookup sees every earlier write of the cell;
// - reads of several statements run in REPEATABLE READ READ ONLY: one
//   snapshot (GetAllPoints, the point and session lists, "active at T");
//   reads of one statement (a calibration, the active one, a page of
//   history) run outside a transaction (ReadStatement below);
// - a serialization failure or deadlock runs the whole transaction again,
//   up to PostgresOptions::max_conflict_retries times with a short jittered
//   pause, then ABORTED;
// - acknowledged = COMMIT returned, with synchronous_commit = on; a
//   connection lost during COMMIT is an unknown outcome (UNAVAILABLE saying
//   so; the request log makes a retry with the same request_id safe);
// - AddPoints is one call of a PL/pgSQL function (handclasp_add_points,
//   schema 2) in autocommit: the one statement is the whole transaction,
//   cell row lock included, and commits before its answer arrives, so a
//   connection lost during it is an unknown outcome too;
// - concurrent AddPoints to one cell through one server share a transaction
//   (a group commit per cell, write_group.h): the cell's row lock is held
//   until the commit has flushed, so without it they would commit one flush
//   at a time. The group's leader runs the calls one after another in one
//   transaction; a group of one is the autocommitted statement above.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "core/status.h"
#include "db/postgres_listener.h"
#include "db/postgres_pool.h"
#include "db/store.h"
#include "db/write_group.h"

namespace handclasp::db::internal {

class PostgresStore final : public Store {
 public:
  PostgresStore(PgConnectSettings settings, PostgresOptions options, std::string description,
                std::unique_ptr<pqxx::connection> first_connection);
  ~PostgresStore() override;

  std::string Describe() const override { return description_; }
  Status Ping() override;
  bool SubscribeActivations(std::function<void(const std::string& cell_id)> on_activation) override;
  WriteStats GetWriteStats() const override;

  // --- cells -----------------------------------------------------------------
  StatusOr<Cell> CreateCell(const Cell& cell, const std::string& peer) override;
  StatusOr<Cell> GetCell(const std::string& cell_id) override;
  StatusOr<Page<Cell>> ListCells(int page_size, const std::string& page_token) override;
  // --- sessions --------------------------------------------------------------
  StatusOr<Session> CreateSession(const Session& session, const std::string& peer,
                                  const RequestKey& request) override;
  StatusOr<Session> GetSession(const std::string& cell_id, int64_t session_id) override;
  StatusOr<Page<Session>> ListSessions(const std::string& cell_id, int page_size,
                                       const std::string& page_token) override;
  StatusOr<Session> CloseSession(const std::string& cell_id, int64_t session_id,
                                 const std::string& actor, const std::string& peer,
                                 const RequestKey& request) override;
  // --- points ----------------------------------------------------------------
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
  // --- calibrations ----------------------------------------------------------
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
  // --- audit, request log ------------------------------------------------------
  StatusOr<Page<AuditEvent>> ListAuditEvents(const std::string& cell_id, int page_size,
                                             const std::string& page_token) override;
  StatusOr<std::optional<LoggedRequest>> FindRequest(const std::string& cell_id,
                                                     RequestMethod method,
                                                     const RequestKey& request) override;

 private:
  enum class TxKind { kRead, kWrite, kAutocommit, kReadStatement };

  template <typename T, typename Body>
  StatusOr<T> Read(const std::string& what, Body&& body) {
    return Run<T>(TxKind::kRead, what, body);
  }
  template <typename T, typename Body>
  StatusOr<T> Write(const std::string& what, Body&& body) {
    return Run<T>(TxKind::kWrite, what, body);
  }
  // body reads with ONE statement (one snapshot) outside a transaction block:
  // one round trip instead of BEGIN, statement, COMMIT. A second statement
  // is allowed only where it needs no common snapshot with the first (a
  // NOT_FOUND that asks whether the cell exists: cells are never deleted).
  template <typename T, typename Body>
  StatusOr<T> ReadStatement(const std::string& what, Body&& body) {
    return Run<T>(TxKind::kReadStatement, what, body);
  }
  // body runs ONE statement outside a transaction block: PostgreSQL runs it
  // as its own transaction and commits it before answering (one round trip
  // instead of BEGIN, statement, COMMIT). A lost connection during it is an
  // unknown outcome.
  template <typename T, typename Body>
  StatusOr<T> Autocommit(const std::string& what, Body&& body) {
    return Run<T>(TxKind::kAutocommit, what, body);
  }

  // body(PgTx&) -> StatusOr<T> in one transaction; the whole transaction
  // runs again on a conflict (see the top of this file).
  template <typename T, typename Body>
  StatusOr<T> Run(TxKind kind, const std::string& what, Body& body) {
    for (int attempt = 0;; ++attempt) {
      bool conflict = false;
      StatusOr<T> result = Status(StatusCode::kInternal, "not run");
      {
        StatusOr<PgPool::Lease> lease = pool_.Acquire();
        if (!lease.ok()) return lease.status().Annotated(what);
        result = RunOnce<T>(kind, what, **lease, body, &conflict);
      }
      if (!conflict) return result;
      if (attempt >= options_.max_conflict_retries) {
        return Status(StatusCode::kAborted,
                      what + ": the transaction conflicted with concurrent ones " +
                          std::to_string(attempt + 1) + " times; retry the call")
            .set_engine_code(result.status().engine_code());
      }
      PauseBeforeRetry(attempt);
    }
  }

  template <typename T, typename Body>
  static StatusOr<T> RunOnce(TxKind kind, const std::string& what, PgConnection& c, Body& body,
                             bool* conflict) {
    bool committing = false;
    try {
      if (kind == TxKind::kAutocommit || kind == TxKind::kReadStatement) {
        pqxx::nontransaction tx(c.raw());
        PgTx t(c, tx);
        committing = kind == TxKind::kAutocommit;  // the statement commits itself
        return body(t);
      }
      if (kind == TxKind::kRead) {
        pqxx::transaction<pqxx::repeatable_read, pqxx::read_only> tx(c.raw());
        PgTx t(c, tx);
        StatusOr<T> result = body(t);
        if (!result.ok()) return result;  // ~transaction rolls back
        committing = true;
        tx.commit();
        return result;
      }
      pqxx::work tx(c.raw());
      PgTx t(c, tx);
      StatusOr<T> result = body(t);
      if (!result.ok()) return result;  // nothing is written
      committing = true;
      tx.commit();
      return result;
    } catch (const std::exception& e) {
      *conflict = IsPgConflict(e);
      Status s = PgError(e, what, committing && kind != TxKind::kRead);
      if (!c.raw().is_open() || s.code() == StatusCode::kUnavailable) c.MarkBroken();
      return s;
    }
  }

  void PauseBeforeRetry(int attempt);

  // What handclasp_add_points answers (postgres_points.cc).
  struct AddPointsOutcome {
    int64_t outcome = 0;
    int64_t first = 0;
    int64_t count = 0;
  };
  // One AddPoints waiting for its cell's group.
  struct PointsWrite : PendingWrite {
    std::string cell_id;
    std::string what;                        // the session's name, for messages
    std::vector<PgParam>* params = nullptr;  // $15 (the time) is set per attempt
    AddPointsOutcome result;                 // when outcome is OK
  };
  // A cell's queue, kept while a write of the cell uses it.
  struct CellQueue {
    WriteQueue<PointsWrite> queue;
    int users = 0;  // guarded by cell_queues_mu_
  };
  // Queues `write` behind the writes of its cell; returns its outcome.
  Status SubmitPoints(PointsWrite* write);
  // The leader's part: `group` (one cell's writes) in one transaction.
  void RunPointsGroup(const std::vector<PointsWrite*>& group);
  // One handclasp_add_points call inside `tx`.
  StatusOr<AddPointsOutcome> CallAddPoints(PgTx& tx, PointsWrite& write);

  // The earlier result of this AddPoints request_id: the stored batch
  // first .. first + count - 1 compared with `points`.
  static StatusOr<AddPointsResult> ReplayPoints(PgTx& tx, const std::string& cell, int64_t session,
                                                const std::string& request_id,
                                                const std::vector<NewPoint>& points, int64_t first,
                                                int64_t count);

  const PgConnectSettings settings_;
  PostgresOptions options_;
  const std::string description_;
  PgPool pool_;

  std::mutex jitter_mu_;
  std::minstd_rand jitter_;  // guarded by jitter_mu_

  std::mutex cell_queues_mu_;
  std::unordered_map<std::string, std::unique_ptr<CellQueue>> cell_queues_;  // cell_queues_mu_
  GroupCounters group_counters_;                                             // GetWriteStats

  std::mutex listener_mu_;
  std::unique_ptr<PgActivationListener> listener_;  // guarded by listener_mu_
};

}  // namespace handclasp::db::internal
