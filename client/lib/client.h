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
// Several servers (handclaspd instances on one shared database): `target`
// "h1:50051,h2:50051" (or `targets`). Calls are spread over them round-robin,
// one address per call, and a call whose address cannot be reached fails
// over to the next within its deadline (client/README.md says which calls
// and why that is safe); watches resume on another address after the last
// event seen.
//
//   handclasp::client::ConnectionOptions options;
//   options.target = "127.0.0.1:50051";
//   handclasp::client::Client client(options);
//   auto cell = client.GetCell("cells/c1");
//   if (!cell.ok()) std::cerr << cell.status().ToString();
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "client/lib/credentials.h"
#include "client/lib/server_list.h"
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
  // HOST:PORT, several separated by commas ("h1:50051,h2:50051"; checked by
  // ParseServerList, server_list.h), or one target with a gRPC scheme.
  std::string target = "127.0.0.1:50051";
  // The addresses as a list; when non-empty it is used instead of `target`.
  std::vector<std::string> targets;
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

namespace internal {
// One server address of a Client: its channel (null when the Client was made
// from a stub) and stub.
struct Endpoint {
  std::string target;
  std::shared_ptr<grpc::Channel> channel;
  std::shared_ptr<v1::HandclaspService::StubInterface> stub;
};
}  // namespace internal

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
  // Blocks until the server has subscribed the stream (it sends its initial
  // metadata then: events from now on are seen) or the stream ended.
  void WaitSubscribed();
  // The address the stream is open on now, and how often it was reopened on
  // an address after its server went away (several addresses only).
  std::string target() const;
  int resumes() const;

 private:
  friend class Client;
  CalibrationWatch() = default;
  // Opens the stream on endpoints_[at_] (request_ with after_sequence the
  // last event seen, if any).
  void Open();
  // After the stream ended with `status`: reopens it on the next address
  // whose channel connects (true), or gives up (false).
  bool Resume(const grpc::Status& status);
  // Sleeps up to `duration`; false when cancelled meanwhile.
  bool SleepUnlessCancelled(std::chrono::milliseconds duration);

  std::shared_ptr<const std::vector<internal::Endpoint>> endpoints_;
  ConnectionOptions options_;
  v1::WatchCalibrationsRequest request_;
  std::optional<std::chrono::system_clock::time_point> deadline_;
  size_t at_ = 0;
  int64_t last_sequence_ = -1;  // of the last event delivered; -1: none yet
  std::chrono::steady_clock::time_point opened_;
  bool got_event_since_open_ = false;
  std::optional<std::chrono::steady_clock::time_point> outage_since_;
  int resumes_ = 0;

  mutable std::mutex mutex_;  // guards context_ (for Cancel), at_ (for target), cancelled_
  std::condition_variable cancel_cv_;
  bool cancelled_ = false;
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
  // The server addresses, in the order given.
  std::vector<std::string> targets() const;
  // Waits until the channel (with several addresses: one of them) is
  // connected or the deadline passes.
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
  // Not OK when the TLS files could not be read or the address list is
  // wrong: every call returns it.
  Status init_status_;
  // One per address (one built from a stub); shared with the watches.
  std::shared_ptr<const std::vector<internal::Endpoint>> endpoints_;
  // The round-robin position (random at first): each call starts at the
  // next address. Shared by copies of this Client.
  std::shared_ptr<std::atomic<uint64_t>> next_ = std::make_shared<std::atomic<uint64_t>>(0);
};

}  // namespace handclasp::client
