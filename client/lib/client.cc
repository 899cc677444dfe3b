#include "client/lib/client.h"

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <optional>
#include <random>
#include <thread>
#include <vector>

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

// Adds the actor and token metadata of `options` to `context`.
void AddCallMetadata(const ConnectionOptions& options, grpc::ClientContext* context) {
  if (!options.actor.empty()) context->AddMetadata("x-handclasp-actor", options.actor);
  if (!options.token.empty()) context->AddMetadata("authorization", "Bearer " + options.token);
}

// Whether `endpoint`'s channel is (or becomes, by `until`) READY, so that a
// call started on it now goes to a server. False when it is in
// TRANSIENT_FAILURE (the last connection attempt failed: refused, no route,
// TLS handshake failed) or SHUTDOWN, or still connecting at `until`: a call
// is then not started there at all, which is what makes trying another
// address safe for every call. A Client made from a stub has no channel:
// always true.
bool Reachable(const internal::Endpoint& endpoint, Clock::time_point until) {
  if (endpoint.channel == nullptr) return true;
  grpc_connectivity_state state = endpoint.channel->GetState(/*try_to_connect=*/true);
  while (state != GRPC_CHANNEL_READY) {
    if (state == GRPC_CHANNEL_TRANSIENT_FAILURE || state == GRPC_CHANNEL_SHUTDOWN) return false;
    if (!endpoint.channel->WaitForStateChange(state, until)) return false;
    state = endpoint.channel->GetState(/*try_to_connect=*/true);
  }
  return true;
}

// The time a call may spend waiting for `endpoint`'s connection when
// `untried` addresses (this one included) are still to be tried before
// `deadline`: an equal share, so that an address whose connection hangs
// (a host that drops packets) leaves time for the others.
Clock::time_point ConnectBudget(Clock::time_point deadline, size_t untried) {
  const auto now = Clock::now();
  if (deadline <= now || untried == 0) return now;
  return now + (deadline - now) / static_cast<int64_t>(untried);
}

}  // namespace

// --- CalibrationWatch ---------------------------------------------------------

CalibrationWatch::~CalibrationWatch() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    cancelled_ = true;
  }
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

void CalibrationWatch::Open() {
  auto context = std::make_unique<grpc::ClientContext>();
  if (deadline_) context->set_deadline(*deadline_);
  AddCallMetadata(options_, context.get());
  v1::WatchCalibrationsRequest request = request_;
  // Resumed: after the last event seen, so that none is lost or repeated.
  if (last_sequence_ >= 0) request.set_after_sequence(last_sequence_);
  reader_.reset();  // the old stream (finished) before its context
  grpc::ClientContext* raw = nullptr;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    context_ = std::move(context);
    raw = context_.get();
    if (cancelled_) raw->TryCancel();  // the call then ends as soon as it starts
  }
  opened_ = std::chrono::steady_clock::now();
  got_event_since_open_ = false;
  reader_ = (*endpoints_)[at_].stub->WatchCalibrations(raw, request);
}

bool CalibrationWatch::SleepUnlessCancelled(std::chrono::milliseconds duration) {
  std::unique_lock<std::mutex> lock(mutex_);
  return !cancel_cv_.wait_for(lock, duration, [this] { return cancelled_; });
}

bool CalibrationWatch::Resume(const grpc::Status& status) {
  // Only a server that went away (or a stream that could not start there)
  // is left for another address; any other end is the watch's answer. One
  // address: no resume, as before (Finish() says UNAVAILABLE).
  const size_t n = endpoints_->size();
  if (n < 2 || status.error_code() != grpc::StatusCode::UNAVAILABLE) return false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (cancelled_) return false;
  }
  const auto now = std::chrono::steady_clock::now();
  // A stream that delivered an event or stayed open for a while worked: this
  // is a new outage. Within one outage the watch keeps trying the addresses
  // for `timeout` (the calls' deadline) and then ends with UNAVAILABLE.
  constexpr auto kWorkedAfter = std::chrono::seconds(1);
  if (!outage_since_ || got_event_since_open_ || now - opened_ >= kWorkedAfter) {
    outage_since_ = now;
  }
  const auto give_up = *outage_since_ + options_.timeout;
  auto backoff = options_.retry.initial_backoff;
  while (true) {
    // One pass: the other addresses in order, the one that failed last (its
    // server may be back already).
    for (size_t k = 1; k <= n; ++k) {
      const size_t candidate = (at_ + k) % n;
      const auto steady_left = give_up - std::chrono::steady_clock::now();
      if (steady_left <= std::chrono::steady_clock::duration::zero()) return false;
      if (deadline_ && Clock::now() >= *deadline_) return false;
      // Waits for the connection in slices, so that Cancel() is not kept
      // waiting behind a slow connect.
      const auto until = Clock::now() + std::chrono::duration_cast<Clock::duration>(steady_left) /
                                            static_cast<int64_t>(n - k + 1);
      bool reachable = false;
      while (!reachable && Clock::now() < until) {
        {
          std::lock_guard<std::mutex> lock(mutex_);
          if (cancelled_) return false;
        }
        const auto slice = std::min(until, Clock::now() + std::chrono::milliseconds(100));
        reachable = Reachable((*endpoints_)[candidate], slice);
        grpc::Channel* channel = (*endpoints_)[candidate].channel.get();
        if (!reachable && channel != nullptr &&
            channel->GetState(false) == GRPC_CHANNEL_TRANSIENT_FAILURE) {
          break;  // refused: the next address, not more waiting here
        }
      }
      if (!reachable) continue;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        at_ = candidate;
        ++resumes_;
      }
      Open();
      return true;
    }
    // No address connected in this pass: wait and try them all again.
    if (std::chrono::steady_clock::now() + backoff >= give_up) return false;
    if (!SleepUnlessCancelled(backoff)) return false;
    backoff =
        std::min(options_.retry.max_backoff, std::chrono::duration_cast<std::chrono::milliseconds>(
                                                 backoff * options_.retry.backoff_multiplier));
  }
}

bool CalibrationWatch::Next(v1::ActivationEvent* event) {
  while (true) {
    if (finished_ || reader_ == nullptr) return false;
    if (reader_->Read(event)) {
      last_sequence_ = event->sequence();
      got_event_since_open_ = true;
      return true;
    }
    const grpc::Status status = reader_->Finish();
    if (!Resume(status)) {
      final_status_ = FromGrpcStatus(status);
      finished_ = true;
      return false;
    }
  }
}

void CalibrationWatch::Cancel() {
  std::lock_guard<std::mutex> lock(mutex_);
  cancelled_ = true;
  if (context_ != nullptr) context_->TryCancel();
  cancel_cv_.notify_all();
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

void CalibrationWatch::WaitSubscribed() {
  if (!finished_ && reader_ != nullptr) reader_->WaitForInitialMetadata();
}

std::string CalibrationWatch::target() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return endpoints_ != nullptr && at_ < endpoints_->size() ? (*endpoints_)[at_].target
                                                           : options_.target;
}

int CalibrationWatch::resumes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return resumes_;
}

// --- Client -------------------------------------------------------------------

Client::Client(ConnectionOptions options) : options_(std::move(options)) {
  std::vector<std::string> targets;
  const Status listed = options_.targets.empty() ? ParseServerList(options_.target, &targets)
                                                 : CheckServerList(options_.targets, &targets);
  if (!listed.ok()) {
    init_status_ = InvalidArgumentError("server address: " + listed.message());
    targets = {options_.target};  // never used for a call
  }
  auto credentials = options_.credentials;
  if (credentials == nullptr) {
    std::string error;
    credentials = MakeChannelCredentials(options_.tls, &error);
    if (credentials == nullptr) {
      if (init_status_.ok()) init_status_ = InvalidArgumentError(error);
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
  // One channel per address, all with the same credentials (TLS checks each
  // server's certificate against its own host name) and the same token.
  auto endpoints = std::make_shared<std::vector<internal::Endpoint>>();
  for (const auto& target : targets) {
    internal::Endpoint endpoint;
    endpoint.target = target;
    endpoint.channel = grpc::CreateCustomChannel(target, credentials, args);
    endpoint.stub = v1::HandclaspService::NewStub(endpoint.channel);
    endpoints->push_back(std::move(endpoint));
  }
  endpoints_ = std::move(endpoints);
  // Each Client starts its round robin at a random address, so that many
  // short-lived processes (a `handclasp` run makes a call or two) spread over
  // the servers too, not only the calls of one long-lived client.
  next_->store(std::random_device{}());
}

Client::Client(std::shared_ptr<v1::HandclaspService::StubInterface> stub, ConnectionOptions options)
    : options_(std::move(options)) {
  auto endpoints = std::make_shared<std::vector<internal::Endpoint>>();
  endpoints->push_back({options_.target, nullptr, std::move(stub)});
  endpoints_ = std::move(endpoints);
}

std::vector<std::string> Client::targets() const {
  std::vector<std::string> out;
  for (const auto& endpoint : *endpoints_) out.push_back(endpoint.target);
  return out;
}

bool Client::WaitForConnected(std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  if (endpoints_->size() == 1) {
    const auto& channel = endpoints_->front().channel;
    return channel == nullptr || channel->WaitForConnected(deadline);
  }
  while (true) {
    for (const auto& endpoint : *endpoints_) {
      if (endpoint.channel == nullptr ||
          endpoint.channel->GetState(/*try_to_connect=*/true) == GRPC_CHANNEL_READY) {
        return true;
      }
    }
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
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
  AddCallMetadata(options_, context);
}

// One call: round-robin over the addresses, failover, retries (README).
//
// An attempt is one pass over the addresses, starting at the call's
// round-robin position. Before every address but the pass's last the call
// checks that the channel is READY (Reachable, within a share of the time
// left); when it is not, the call is not started there (nothing reached a
// server) and goes on to the next address: this is safe for every call,
// CreateCell included. A call that was started and failed with UNAVAILABLE
// may have reached a server; only the retryable calls (`idempotent`: reads,
// and writes carrying a request id, which the server answers exactly once
// from the shared database) go on to the next address then. When the pass
// is over (every address tried once) the RetryPolicy decides as it always
// did: back off and make another pass, up to max_attempts, within the
// deadline. With one address this is exactly the single-channel behaviour.
template <typename Request, typename Response, typename Method>
StatusOr<Response> Client::Call(const Request& request, bool idempotent, Method method) {
  if (!init_status_.ok()) return init_status_;
  const auto deadline = Clock::now() + options_.timeout;
  const auto& endpoints = *endpoints_;
  const size_t n = endpoints.size();
  size_t at = n > 1 ? static_cast<size_t>(next_->fetch_add(1) % n) : 0;
  const int attempts = idempotent ? std::max(1, options_.retry.max_attempts) : 1;
  auto backoff = options_.retry.initial_backoff;
  grpc::Status status;
  int attempt = 1;
  size_t tried_in_pass = 0;
  while (true) {
    const internal::Endpoint& endpoint = endpoints[at % n];
    ++tried_in_pass;
    const bool more_in_pass = tried_in_pass < n;
    ++at;
    if (more_in_pass && !Reachable(endpoint, ConnectBudget(deadline, n - tried_in_pass + 1))) {
      status = grpc::Status(grpc::StatusCode::UNAVAILABLE,
                            "cannot connect to " + endpoint.target + " (not tried)");
      continue;  // not started: the next address
    }
    grpc::ClientContext context;
    Prepare(&context, deadline);
    Response response;
    status = method(*endpoint.stub, &context, request, &response);
    if (status.ok()) return response;
    if (idempotent && options_.retry.wait_when_busy) {
      if (const auto wait = BusyPushback(status, context); wait.has_value()) {
        if (Clock::now() + *wait >= deadline) break;
        std::this_thread::sleep_for(*wait);
        tried_in_pass = 0;  // a refusal by a busy server is not a failed attempt
        continue;
      }
    }
    if (!idempotent || status.error_code() != grpc::StatusCode::UNAVAILABLE) break;
    if (more_in_pass) continue;  // failover: the next address at once
    if (attempt == attempts || Clock::now() + backoff >= deadline) break;
    std::this_thread::sleep_for(backoff);
    backoff =
        std::min(options_.retry.max_backoff, std::chrono::duration_cast<std::chrono::milliseconds>(
                                                 backoff * options_.retry.backoff_multiplier));
    ++attempt;
    tried_in_pass = 0;
  }
  return FromGrpcStatus(status);
}

// Req and Resp are type names: they cannot take parentheses.
// NOLINTBEGIN(bugprone-macro-parentheses)
#define HANDCLASP_CALL(Method, Req, Resp, idempotent)                                   \
  Call<Req, Resp>(request, idempotent,                                                  \
                  [](v1::HandclaspService::StubInterface& stub, grpc::ClientContext* c, \
                     const Req& r, Resp* out) { return stub.Method(c, r, out); })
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
  watch->endpoints_ = endpoints_;
  watch->options_ = options_;
  watch->request_ = request;
  if (timeout) watch->deadline_ = Clock::now() + *timeout;
  if (!init_status_.ok()) {
    watch->context_ = std::make_unique<grpc::ClientContext>();
    watch->finished_ = true;
    watch->final_status_ = init_status_;
    return watch;
  }
  // The first address (round-robin) whose channel connects; the last one is
  // opened whatever its state, and a stream that fails goes on through
  // Resume like a stream whose server went away.
  const size_t n = endpoints_->size();
  size_t at = n > 1 ? static_cast<size_t>(next_->fetch_add(1) % n) : 0;
  const auto connect_deadline = Clock::now() + (timeout ? *timeout : options_.timeout);
  for (size_t k = 1; k < n; ++k, ++at) {
    if (Reachable((*endpoints_)[at % n], ConnectBudget(connect_deadline, n - k + 1))) break;
  }
  watch->at_ = at % n;
  watch->Open();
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
