// The C++ client library of the handclasp service (google-cloud-cpp style):
// every call has a deadline, returns a StatusOr<T>, and transient failures
// (UNAVAILABLE) are retried with exponential backoff -- but only for calls
// that are safe to repeat: Get*, List*, Compare, and the writes that carry a
// request_id: AddPoints, CreateSession, CloseSession, ExcludePoint,
// SolveSession, ActivateCalibration and RejectCalibration. For those the
// library makes a fresh random id per call when the caller gave none and
// sends the same id on every retry of that call, so a retry after a lost
// answer lands once (the server returns the first call's result).
// CreateCell is never retried (a repeat is ALREADY_EXISTS).
//
//   handclasp::client::ConnectionOptions options;
//   options.target = "127.0.0.1:50051";
//   handclasp::client::Client client(options);
//   auto cell = client.GetCell("cells/c1");
//   if (!cell.ok()) std::cerr << cell.status().ToString();
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "client/lib/credentials.h"
#include "core/status.h"
#include "handclasp/v1/handclasp.grpc.pb.h"

namespace handclasp::client {

namespace v1 = ::handclasp::v1;

// Calls return the project's StatusOr<T> (core/status.h): the grpc::Status
// of the call becomes a handclasp::Status with the same code and message,
// and the server's machine-readable reason (Status::reason(), "" when the
// error came from gRPC itself), in one place, FromGrpcStatus() below.
Status FromGrpcStatus(const grpc::Status& status);

struct RetryPolicy {
  int max_attempts = 3;  // 1 = no retry
  std::chrono::milliseconds initial_backoff{100};
  double backoff_multiplier = 4.0;  // 100 ms, then 400 ms
  std::chrono::milliseconds max_backoff{400};
  // A server whose solve pool is full answers RESOURCE_EXHAUSTED before doing
  // anything, with the trailer "grpc-retry-pushback-ms" saying when to come
  // back. The retryable calls then wait that long (with +-20% jitter, so that
  // refused clients do not return together) and try again, as often as the
  // call's deadline allows; these waits do not count towards max_attempts.
  // false: the refusal is returned at once.
  bool wait_when_busy = true;
};

struct ConnectionOptions {
  std::string target = "127.0.0.1:50051";  // HOST:PORT or any gRPC target
  // Deadline of each call, counted from its start (retries included).
  std::chrono::milliseconds timeout{10000};
  // Sent as metadata "x-handclasp-actor" (who is calling), if non-empty.
  std::string actor;
  // Sent as "authorization: Bearer <token>", if non-empty (servers run with
  // --tokens require it; the token's name then replaces `actor`).
  std::string token;
  RetryPolicy retry;
  // TLS / mutual TLS from PEM files; used when `credentials` is null.
  TlsOptions tls;
  // Default (null, no tls files): insecure (plain TCP), for loopback and tests.
  std::shared_ptr<grpc::ChannelCredentials> credentials;
};

// A WatchCalibrations stream. Not copyable; destroying it cancels the call.
class CalibrationWatch {
 public:
  ~CalibrationWatch();
  CalibrationWatch(const CalibrationWatch&) = delete;
  CalibrationWatch& operator=(const CalibrationWatch&) = delete;

  // Blocks until the next event (true) or the end of the stream (false).
  bool Next(v1::ActivationEvent* event);
  // Ends the stream from any thread; Next() then returns false.
  void Cancel();
  // After Next() returned false: why the stream ended (CANCELLED after
  // Cancel(), UNAVAILABLE when the server shuts down, ...).
  Status Finish();

 private:
  friend class Client;
  CalibrationWatch() = default;
  std::unique_ptr<grpc::ClientContext> context_;
  std::unique_ptr<grpc::ClientReaderInterface<v1::ActivationEvent>> reader_;
  bool finished_ = false;
  Status final_status_;
};

class Client {
 public:
  explicit Client(ConnectionOptions options);
  // For tests: any stub (e.g. a mock of v1::HandclaspService::StubInterface).
  Client(std::shared_ptr<v1::HandclaspService::StubInterface> stub, ConnectionOptions options);

  const ConnectionOptions& options() const { return options_; }
  // Waits until the channel is connected or the deadline passes.
  bool WaitForConnected(std::chrono::milliseconds timeout);

  // --- cells
  StatusOr<v1::Cell> CreateCell(const std::string& cell_id, const v1::Cell& cell);
  StatusOr<v1::Cell> GetCell(const std::string& name);
  StatusOr<v1::ListCellsResponse> ListCells(const v1::ListCellsRequest& request);

  // --- sessions
  // The writes below take a request_id; empty: a random one for this call.
  StatusOr<v1::Session> CreateSession(const std::string& parent, const v1::Session& session,
                                      const std::string& request_id = {});
  StatusOr<v1::Session> GetSession(const std::string& name);
  StatusOr<v1::ListSessionsResponse> ListSessions(const v1::ListSessionsRequest& request);
  StatusOr<v1::Session> CloseSession(const std::string& name, const std::string& request_id = {});

  // --- points. request_id empty: a random one is generated for this call.
  StatusOr<v1::AddPointsResponse> AddPoints(v1::AddPointsRequest request);
  StatusOr<v1::ListPointsResponse> ListPoints(const v1::ListPointsRequest& request);
  StatusOr<v1::Point> ExcludePoint(const std::string& name, const std::string& reason,
                                   const std::string& request_id = {});

  // --- calibrations. SolveSession: request.request_id empty (and not
  // validate_only): a random one for this call.
  StatusOr<v1::Calibration> SolveSession(v1::SolveSessionRequest request);
  StatusOr<v1::ListCalibrationsResponse> ListCalibrations(
      const v1::ListCalibrationsRequest& request);
  // name: ".../calibrations/{version}" or ".../calibrations/active".
  StatusOr<v1::Calibration> GetCalibration(const std::string& name);
  StatusOr<v1::Calibration> GetCalibration(const v1::GetCalibrationRequest& request);
  StatusOr<v1::Calibration> ActivateCalibration(const std::string& name, const std::string& reason,
                                                const std::string& request_id = {});
  StatusOr<v1::Calibration> RejectCalibration(const std::string& name, const std::string& reason,
                                              const std::string& request_id = {});
  StatusOr<v1::CompareCalibrationsResponse> CompareCalibrations(
      const v1::CompareCalibrationsRequest& request);

  // --- audit: the cell's changes, newest first.
  StatusOr<v1::ListAuditEventsResponse> ListAuditEvents(const v1::ListAuditEventsRequest& request);

  // Opens a watch stream; it has no deadline unless `timeout` is given.
  std::unique_ptr<CalibrationWatch> WatchCalibrations(
      const v1::WatchCalibrationsRequest& request,
      std::optional<std::chrono::milliseconds> timeout = std::nullopt);

  // A random 128-bit request id (32 hex digits).
  static std::string NewRequestId();
  // `request_id`, or a new random one when it is empty.
  static std::string RequestIdOrNew(const std::string& request_id);

 private:
  void Prepare(grpc::ClientContext* context, std::chrono::system_clock::time_point deadline) const;
  template <typename Request, typename Response, typename Method>
  StatusOr<Response> Call(const Request& request, bool idempotent, Method method);

  ConnectionOptions options_;
  // Not OK when the TLS files could not be read: every call returns it.
  Status init_status_;
  std::shared_ptr<grpc::Channel> channel_;  // null when built from a stub
  std::shared_ptr<v1::HandclaspService::StubInterface> stub_;
};

}  // namespace handclasp::client
