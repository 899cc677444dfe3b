#include "client/lib/client.h"

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <optional>
#include <random>
#include <thread>

#include "proto/error_info.h"

namespace handclasp::client {

using Clock = std::chrono::system_clock;

namespace {

// How long a busy server asked to wait ("grpc-retry-pushback-ms" on a
// RESOURCE_EXHAUSTED answer), jittered by +-20%; nullopt for any other
// answer, or a trailer that is not a plain number of milliseconds.
std::optional<std::chrono::milliseconds> BusyPushback(const grpc::Status& status,
                                                      const grpc::ClientContext& context) {
  if (status.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) return std::nullopt;
  const auto& trailers = context.GetServerTrailingMetadata();
  const auto it = trailers.find("grpc-retry-pushback-ms");
  if (it == trailers.end()) return std::nullopt;
  int64_t ms = 0;
  const char* begin = it->second.data();
  const char* end = begin + it->second.size();
  const auto [ptr, ec] = std::from_chars(begin, end, ms);
  if (ec != std::errc() || ptr != end || ms < 0) return std::nullopt;
  // At least 50 ms, so that a hint of 0 does not become a busy loop.
  ms = std::max<int64_t>(ms, 50);
  thread_local std::mt19937_64 rng{std::random_device{}()};
  std::uniform_real_distribution<double> jitter(0.8, 1.2);
  return std::chrono::milliseconds(static_cast<int64_t>(static_cast<double>(ms) * jitter(rng)));
}

}  // namespace

// --- CalibrationWatch ---------------------------------------------------------

CalibrationWatch::~CalibrationWatch() {
  if (!finished_ && context_ != nullptr) {
    context_->TryCancel();
    if (reader_ != nullptr) {
      v1::ActivationEvent ignored;
      while (reader_->Read(&ignored)) {
      }
      reader_->Finish().ok();
    }
  }
}

bool CalibrationWatch::Next(v1::ActivationEvent* event) {
  if (finished_ || reader_ == nullptr) return false;
  return reader_->Read(event);
}

void CalibrationWatch::Cancel() {
  if (context_ != nullptr) context_->TryCancel();
}

Status CalibrationWatch::Finish() {
  if (!finished_ && reader_ != nullptr) {
    v1::ActivationEvent ignored;
    while (reader_->Read(&ignored)) {
    }
    final_status_ = FromGrpcStatus(reader_->Finish());
    finished_ = true;
  }
  return final_status_;
}

// --- Client -------------------------------------------------------------------

Client::Client(ConnectionOptions options) : options_(std::move(options)) {
  auto credentials = options_.credentials;
  if (credentials == nullptr) {
    std::string error;
    credentials = MakeChannelCredentials(options_.tls, &error);
    if (credentials == nullptr) {
      init_status_ = InvalidArgumentError(error);
      credentials = grpc::InsecureChannelCredentials();  // never used for a call
    }
  }
  // A full calibration of a large session (point names and residuals of up
  // to 100,000 points) is larger than gRPC's default 4 MiB receive limit.
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 * 1024 * 1024);
  // After a server restart gRPC's defaults (1 s backoff growing to 120 s,
  // 30 s between re-resolutions) kept clients away for up to 9 s in the
  // crash test; a cell PC or job should be back within a second or so.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 250);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 250);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 5000);
  args.SetInt(GRPC_ARG_DNS_MIN_TIME_BETWEEN_RESOLUTIONS_MS, 1000);
  channel_ = grpc::CreateCustomChannel(options_.target, credentials, args);
  stub_ = v1::HandclaspService::NewStub(channel_);
}

Client::Client(std::shared_ptr<v1::HandclaspService::StubInterface> stub, ConnectionOptions options)
    : options_(std::move(options)), stub_(std::move(stub)) {}

bool Client::WaitForConnected(std::chrono::milliseconds timeout) {
  if (channel_ == nullptr) return true;
  return channel_->WaitForConnected(Clock::now() + timeout);
}

std::string Client::NewRequestId() {
  static thread_local std::mt19937_64 rng([] {
    std::random_device rd;
    std::seed_seq seq{rd(), rd(), rd(), rd()};
    return std::mt19937_64(seq);
  }());
  static constexpr char kHex[] = "0123456789abcdef";
  std::string id;
  for (int word = 0; word < 2; ++word) {
    uint64_t v = rng();
    for (int i = 0; i < 16; ++i) {
      id.push_back(kHex[v & 0xf]);
      v >>= 4;
    }
  }
  return id;
}

std::string Client::RequestIdOrNew(const std::string& request_id) {
  return request_id.empty() ? NewRequestId() : request_id;
}

void Client::Prepare(grpc::ClientContext* context, Clock::time_point deadline) const {
  context->set_deadline(deadline);
  if (!options_.actor.empty()) {
    context->AddMetadata("x-handclasp-actor", options_.actor);
  }
  if (!options_.token.empty()) {
    context->AddMetadata("authorization", "Bearer " + options_.token);
  }
}

template <typename Request, typename Response, typename Method>
StatusOr<Response> Client::Call(const Request& request, bool idempotent, Method method) {
  if (!init_status_.ok()) return init_status_;
  const auto deadline = Clock::now() + options_.timeout;
  const int attempts = idempotent ? std::max(1, options_.retry.max_attempts) : 1;
  auto backoff = options_.retry.initial_backoff;
  grpc::Status status;
  for (int attempt = 1; attempt <= attempts; ++attempt) {
    grpc::ClientContext context;
    Prepare(&context, deadline);
    Response response;
    status = method(&context, request, &response);
    if (status.ok()) return response;
    if (idempotent && options_.retry.wait_when_busy) {
      if (const auto wait = BusyPushback(status, context); wait.has_value()) {
        if (Clock::now() + *wait >= deadline) break;
        std::this_thread::sleep_for(*wait);
        --attempt;  // a refusal by a busy server is not a failed attempt
        continue;
      }
    }
    if (status.error_code() != grpc::StatusCode::UNAVAILABLE || attempt == attempts ||
        Clock::now() + backoff >= deadline) {
      break;
    }
    std::this_thread::sleep_for(backoff);
    backoff =
        std::min(options_.retry.max_backoff, std::chrono::duration_cast<std::chrono::milliseconds>(
                                                 backoff * options_.retry.backoff_multiplier));
  }
  return FromGrpcStatus(status);
}

// Req and Resp are type names: they cannot take parentheses.
// NOLINTBEGIN(bugprone-macro-parentheses)
#define HANDCLASP_CALL(Method, Req, Resp, idempotent)                                            \
  Call<Req, Resp>(request, idempotent, [this](grpc::ClientContext* c, const Req& r, Resp* out) { \
    return stub_->Method(c, r, out);                                                             \
  })
// NOLINTEND(bugprone-macro-parentheses)

StatusOr<v1::Cell> Client::CreateCell(const std::string& cell_id, const v1::Cell& cell) {
  v1::CreateCellRequest request;
  request.set_cell_id(cell_id);
  *request.mutable_cell() = cell;
  return HANDCLASP_CALL(CreateCell, v1::CreateCellRequest, v1::Cell, false);
}

StatusOr<v1::Cell> Client::GetCell(const std::string& name) {
  v1::GetCellRequest request;
  request.set_name(name);
  return HANDCLASP_CALL(GetCell, v1::GetCellRequest, v1::Cell, true);
}

StatusOr<v1::ListCellsResponse> Client::ListCells(const v1::ListCellsRequest& request) {
  return HANDCLASP_CALL(ListCells, v1::ListCellsRequest, v1::ListCellsResponse, true);
}

// The writes with a request_id: one id per call, the same on every attempt,
// so they are retried like reads (the server replays a repeat).

StatusOr<v1::Session> Client::CreateSession(const std::string& parent, const v1::Session& session,
                                            const std::string& request_id) {
  v1::CreateSessionRequest request;
  request.set_parent(parent);
  *request.mutable_session() = session;
  request.set_request_id(RequestIdOrNew(request_id));
  return HANDCLASP_CALL(CreateSession, v1::CreateSessionRequest, v1::Session, true);
}

StatusOr<v1::Session> Client::GetSession(const std::string& name) {
  v1::GetSessionRequest request;
  request.set_name(name);
  return HANDCLASP_CALL(GetSession, v1::GetSessionRequest, v1::Session, true);
}

StatusOr<v1::ListSessionsResponse> Client::ListSessions(const v1::ListSessionsRequest& request) {
  return HANDCLASP_CALL(ListSessions, v1::ListSessionsRequest, v1::ListSessionsResponse, true);
}

StatusOr<v1::Session> Client::CloseSession(const std::string& name, const std::string& request_id) {
  v1::CloseSessionRequest request;
  request.set_name(name);
  request.set_request_id(RequestIdOrNew(request_id));
  return HANDCLASP_CALL(CloseSession, v1::CloseSessionRequest, v1::Session, true);
}

StatusOr<v1::AddPointsResponse> Client::AddPoints(v1::AddPointsRequest request) {
  request.set_request_id(RequestIdOrNew(request.request_id()));
  return HANDCLASP_CALL(AddPoints, v1::AddPointsRequest, v1::AddPointsResponse, true);
}

StatusOr<v1::ListPointsResponse> Client::ListPoints(const v1::ListPointsRequest& request) {
  return HANDCLASP_CALL(ListPoints, v1::ListPointsRequest, v1::ListPointsResponse, true);
}

StatusOr<v1::Point> Client::ExcludePoint(const std::string& name, const std::string& reason,
                                         const std::string& request_id) {
  v1::ExcludePointRequest request;
  request.set_name(name);
  request.set_reason(reason);
  request.set_request_id(RequestIdOrNew(request_id));
  return HANDCLASP_CALL(ExcludePoint, v1::ExcludePointRequest, v1::Point, true);
}

StatusOr<v1::Calibration> Client::SolveSession(v1::SolveSessionRequest request) {
  // validate_only writes nothing, so it is safe to repeat without an id.
  if (!request.validate_only()) request.set_request_id(RequestIdOrNew(request.request_id()));
  return HANDCLASP_CALL(SolveSession, v1::SolveSessionRequest, v1::Calibration, true);
}

StatusOr<v1::ListCalibrationsResponse> Client::ListCalibrations(
    const v1::ListCalibrationsRequest& request) {
  return HANDCLASP_CALL(ListCalibrations, v1::ListCalibrationsRequest, v1::ListCalibrationsResponse,
                        true);
}

StatusOr<v1::ListAuditEventsResponse> Client::ListAuditEvents(
    const v1::ListAuditEventsRequest& request) {
  return HANDCLASP_CALL(ListAuditEvents, v1::ListAuditEventsRequest, v1::ListAuditEventsResponse,
                        true);
}

StatusOr<v1::Calibration> Client::GetCalibration(const std::string& name) {
  v1::GetCalibrationRequest request;
  request.set_name(name);
  return GetCalibration(request);
}

StatusOr<v1::Calibration> Client::GetCalibration(const v1::GetCalibrationRequest& request) {
  return HANDCLASP_CALL(GetCalibration, v1::GetCalibrationRequest, v1::Calibration, true);
}

StatusOr<v1::Calibration> Client::ActivateCalibration(const std::string& name,
                                                      const std::string& reason,
                                                      const std::string& request_id) {
  v1::ActivateCalibrationRequest request;
  request.set_name(name);
  request.set_reason(reason);
  request.set_request_id(RequestIdOrNew(request_id));
  return HANDCLASP_CALL(ActivateCalibration, v1::ActivateCalibrationRequest, v1::Calibration, true);
}

StatusOr<v1::Calibration> Client::RejectCalibration(const std::string& name,
                                                    const std::string& reason,
                                                    const std::string& request_id) {
  v1::RejectCalibrationRequest request;
  request.set_name(name);
  request.set_reason(reason);
  request.set_request_id(RequestIdOrNew(request_id));
  return HANDCLASP_CALL(RejectCalibration, v1::RejectCalibrationRequest, v1::Calibration, true);
}

StatusOr<v1::CompareCalibrationsResponse> Client::CompareCalibrations(
    const v1::CompareCalibrationsRequest& request) {
  return HANDCLASP_CALL(CompareCalibrations, v1::CompareCalibrationsRequest,
                        v1::CompareCalibrationsResponse, true);
}

#undef HANDCLASP_CALL

std::unique_ptr<CalibrationWatch> Client::WatchCalibrations(
    const v1::WatchCalibrationsRequest& request, std::optional<std::chrono::milliseconds> timeout) {
  std::unique_ptr<CalibrationWatch> watch(new CalibrationWatch());
  watch->context_ = std::make_unique<grpc::ClientContext>();
  if (timeout) watch->context_->set_deadline(Clock::now() + *timeout);
  if (!options_.actor.empty()) {
    watch->context_->AddMetadata("x-handclasp-actor", options_.actor);
  }
  if (!options_.token.empty()) {
    watch->context_->AddMetadata("authorization", "Bearer " + options_.token);
  }
  if (!init_status_.ok()) {
    watch->finished_ = true;
    watch->final_status_ = init_status_;
    return watch;
  }
  watch->reader_ = stub_->WatchCalibrations(watch->context_.get(), request);
  return watch;
}

Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return OkStatus();
  // Same numbers by contract (core/status.h); a code outside the table
  // (a newer server or a broken peer) keeps its number.
  Status out(static_cast<StatusCode>(status.error_code()), status.error_message());
  // The machine-readable reason, when the server sent one (proto/error_info.h);
  // errors made by gRPC itself (server away, deadline) carry none.
  if (auto info = rpc::DecodeErrorDetails(status.error_details()); info.has_value()) {
    out.set_reason(info->reason);
  }
  return out;
}

}  // namespace handclasp::client
