// Prometheus metrics of handclaspd (`--metrics-listen HOST:PORT`, off by
// default), served by prometheus-cpp's exposer at http://HOST:PORT/metrics.
//
// gRPC calls, with the names Prometheus users know from go-grpc-prometheus,
// counted by a server interceptor (so health, reflection and undecodable
// requests count too), labelled grpc_service, grpc_method, grpc_type:
//   grpc_server_started_total             calls started
//   grpc_server_handled_total{grpc_code}  calls finished, by status code
//   grpc_server_handling_seconds          histogram of the call duration
// The service's own:
//   handclasp_store_commit_seconds{operation}  one write transaction of the
//       store, from BEGIN IMMEDIATE to the durable COMMIT (histogram; counted
//       by MeteredStore around every write function)
//   handclasp_store_commit_points              points per AddPoints batch
//                                              that was stored (histogram)
//   handclasp_solve_seconds{estimator,family}  core solve time (histogram)
//   handclasp_solve_queue_depth                solves waiting for a solver
//                                              (SetSolveQueueDepth; 0 while
//                                              solves run on the call's thread)
//   handclasp_watch_streams                    open WatchCalibrations streams
// computed at scrape time from the store (bounded: at most kMaxCellsScraped
// cells, by id):
//   handclasp_database_bytes{file="db"|"wal"}  size of the SQLite file and its WAL
//   handclasp_store_write_transactions_total   write transactions (group commit)
//   handclasp_store_writes_total               writes they carried
//   handclasp_store_largest_write_group        the most writes in one of them
//   handclasp_cells                            number of cells (all of them)
//   handclasp_active_calibration_version{cell} the active version, 0 = none
//   handclasp_active_calibration_age_seconds{cell}  since the active version
//                                              was computed (absent: none)
//
// Metrics are process-wide (like the log): main() starts one Metrics and
// installs it; with none installed every Observe* below is a no-op, so the
// handlers call them unconditionally.
#pragma once

#include <grpcpp/support/server_interceptor.h>

#include <memory>
#include <string>
#include <string_view>

#include "core/estimator.h"
#include "core/status.h"
#include "core/tool_fit.h"
#include "db/store.h"

namespace handclasp::server {

// Per-cell gauges cover at most this many cells (the first by id), so that a
// scrape does bounded work however large the store grows.
inline constexpr int kMaxCellsScraped = 1000;

class Metrics {
 public:
  // Serves /metrics on `listen` (HOST:PORT; PORT 0 = any free port). `store`
  // (must outlive the Metrics) and `db_path` feed the scrape-time gauges.
  // kInvalidArgument / kUnavailable when the address cannot be bound.
  static StatusOr<std::unique_ptr<Metrics>> Start(const std::string& listen, db::Store* store,
                                                  const std::string& db_path);
  ~Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  // The bound port (the chosen one for PORT 0).
  int port() const;

  struct Impl;

 private:
  friend void InstallMetrics(Metrics* metrics);
  explicit Metrics(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Makes `metrics` the process's metrics (null: none); it must stay alive
// until replaced by null.
void InstallMetrics(Metrics* metrics);

// The interceptor behind grpc_server_* and handclasp_watch_streams. Register
// it after the ParseErrorInterceptor, so that it sees the status that
// interceptor substitutes for an undecodable request.
class MetricsInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;
};

// One write transaction of the store took `seconds`.
void ObserveStoreCommit(std::string_view operation, double seconds);
// An AddPoints batch of `points` points was stored.
void ObserveStoredBatch(size_t points);
// core::Solve, timed and observed in handclasp_solve_seconds.
StatusOr<Solution> MeteredSolve(const Problem& problem, EstimatorKind kind);
// The same for the joint fit with tool offsets (core/tool_fit.h).
StatusOr<Solution> MeteredToolSolve(const ToolProblem& problem, EstimatorKind kind);
// Hook for a solve pool: the number of solves waiting for a solver.
void SetSolveQueueDepth(int depth);

// "about_z" | "known_tilt" | "free": the family label (bounded, unlike the
// family's description, which carries the tilt).
std::string_view FamilyLabel(FamilyKind kind);

}  // namespace handclasp::server
