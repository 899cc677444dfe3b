// The handclasp.v1.HandclaspService implementation. Handlers are thin (as in
// TensorFlow Serving's prediction_service_impl): validate the request, call
// the store (db/) or the calibration core (core/), and convert the domain
// status to a gRPC status in one place (status_map.h). Every request is run
// through one wrapper that logs one line (method, cell, code, duration) and
// turns any escaped exception into INTERNAL, so no request can crash the
// server.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>

#include "db/store.h"
#include "handclasp/v1/handclasp.grpc.pb.h"
#include "server/solve_pool.h"

namespace handclasp::server {

namespace v1 = ::handclasp::v1;

class TokenStore;  // server/auth.h

struct ServiceOptions {
  // How often a WatchCalibrations stream polls the activation log (in
  // addition to being woken by activations made through this server).
  std::chrono::milliseconds watch_poll_interval{150};
  // Tokens every call must present (server/auth.h); null: no authentication
  // (loopback only, enforced by handclaspd). Must outlive the service.
  const TokenStore* tokens = nullptr;
  // Each watch stream holds a server thread for its whole life; beyond this
  // many open at once a new one gets RESOURCE_EXHAUSTED, so that watchers
  // cannot take every thread from the other calls (keep it well below the
  // server's thread limit).
  int max_watches = 64;
  // SolveSession's solves run on this pool (solve_pool.h), not on the RPC
  // threads: at most `threads` at once, at most `max_queued` waiting; keep
  // threads + max_queued well below the server's thread limit, so that
  // AddPoints and the reads always find a thread.
  SolvePoolOptions solve_pool;
};

class HandclaspServiceImpl final : public v1::HandclaspService::Service {
 public:
  // `store` must outlive the service.
  explicit HandclaspServiceImpl(db::Store* store, ServiceOptions options = {});

  // Ends the WatchCalibrations streams (with UNAVAILABLE, so that clients
  // reconnect elsewhere) and makes new ones fail; call before
  // grpc::Server::Shutdown.
  void BeginShutdown();
  // After the shutdown grace period: stops the running solves through their
  // stop checks (they answer CANCELLED and store nothing) and withdraws the
  // queued ones, instead of waiting for them.
  void CancelSolves();

  grpc::Status CreateCell(grpc::ServerContext* context, const v1::CreateCellRequest* request,
                          v1::Cell* response) override;
  grpc::Status GetCell(grpc::ServerContext* context, const v1::GetCellRequest* request,
                       v1::Cell* response) override;
  grpc::Status ListCells(grpc::ServerContext* context, const v1::ListCellsRequest* request,
                         v1::ListCellsResponse* response) override;
  grpc::Status CreateSession(grpc::ServerContext* context, const v1::CreateSessionRequest* request,
                             v1::Session* response) override;
  grpc::Status GetSession(grpc::ServerContext* context, const v1::GetSessionRequest* request,
                          v1::Session* response) override;
  grpc::Status ListSessions(grpc::ServerContext* context, const v1::ListSessionsRequest* request,
                            v1::ListSessionsResponse* response) override;
  grpc::Status CloseSession(grpc::ServerContext* context, const v1::CloseSessionRequest* request,
                            v1::Session* response) override;
  grpc::Status AddPoints(grpc::ServerContext* context, const v1::AddPointsRequest* request,
                         v1::AddPointsResponse* response) override;
  grpc::Status ListPoints(grpc::ServerContext* context, const v1::ListPointsRequest* request,
                          v1::ListPointsResponse* response) override;
  grpc::Status ExcludePoint(grpc::ServerContext* context, const v1::ExcludePointRequest* request,
                            v1::Point* response) override;
  grpc::Status SolveSession(grpc::ServerContext* context, const v1::SolveSessionRequest* request,
                            v1::Calibration* response) override;
  grpc::Status ListCalibrations(grpc::ServerContext* context,
                                const v1::ListCalibrationsRequest* request,
                                v1::ListCalibrationsResponse* response) override;
  grpc::Status GetCalibration(grpc::ServerContext* context,
                              const v1::GetCalibrationRequest* request,
                              v1::Calibration* response) override;
  grpc::Status ActivateCalibration(grpc::ServerContext* context,
                                   const v1::ActivateCalibrationRequest* request,
                                   v1::Calibration* response) override;
  grpc::Status RejectCalibration(grpc::ServerContext* context,
                                 const v1::RejectCalibrationRequest* request,
                                 v1::Calibration* response) override;
  grpc::Status CompareCalibrations(grpc::ServerContext* context,
                                   const v1::CompareCalibrationsRequest* request,
                                   v1::CompareCalibrationsResponse* response) override;
  grpc::Status WatchCalibrations(grpc::ServerContext* context,
                                 const v1::WatchCalibrationsRequest* request,
                                 grpc::ServerWriter<v1::ActivationEvent>* writer) override;
  grpc::Status ListAuditEvents(grpc::ServerContext* context,
                               const v1::ListAuditEventsRequest* request,
                               v1::ListAuditEventsResponse* response) override;

  // Wakes every watch stream to read the activation log again: after an
  // activation through this server, or when the store reports one made
  // through another (db::Store::SubscribeActivations).
  void NotifyWatchers();

 private:
  // Runs one handler (handler.h): authentication and authorization when
  // options.tokens is set, exceptions to INTERNAL, one log line.
  template <typename Request, typename Body>
  grpc::Status Run(const char* method, grpc::ServerContext* context, const Request* request,
                   Body&& body);
  // Resolves ".../{version}" or ".../active" (optionally at a time)
  // (calibrations_service.cc).
  grpc::Status ResolveCalibration(const std::string& name,
                                  const google::protobuf::Timestamp* at_time, db::Calibration* out);

  db::Store* store_;
  ServiceOptions options_;
  std::mutex watch_mutex_;
  std::condition_variable watch_cv_;
  uint64_t activation_generation_ = 0;  // guarded by watch_mutex_
  std::atomic<bool> shutting_down_{false};
  std::atomic<int> open_watches_{0};
  std::unique_ptr<SolvePool> solve_pool_;
};

}  // namespace handclasp::server
