#include "server/call_gate.h"

#include <google/protobuf/descriptor.h>
#include <grpc/byte_buffer.h>
#include <grpcpp/impl/rpc_service_method.h>
#include <grpcpp/support/method_handler.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <exception>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>

#include "core/error_reason.h"
#include "core/status.h"
#include "server/auth.h"
#include "server/handler.h"
#include "server/log_format.h"
#include "server/parse_error_interceptor.h"
#include "server/service.h"
#include "server/status_map.h"

namespace handclasp::server {
namespace {

using grpc::internal::MethodHandler;
using grpc::internal::RpcMethod;
using grpc::internal::RpcServiceMethod;
using Base = v1::HandclaspService::Service;

constexpr const char* kServiceFullName = "handclasp.v1.HandclaspService";

// The call this thread serves, as the gate admitted it; set for the
// duration of the generated handler (synchronous: the handler runs on this
// thread and returns before the gate's RunHandler does).
struct GateCall {
  const grpc::ServerContextBase* context = nullptr;
  const TokenEntry* token = nullptr;  // null without tokens
  TokenLimits* limits = nullptr;      // null without per-token limits
  TokenLimits::Slot call_slot;
};
thread_local const GateCall* t_gate_call = nullptr;

struct GateCallScope {
  explicit GateCallScope(const GateCall* call) { t_gate_call = call; }
  ~GateCallScope() { t_gate_call = nullptr; }
  GateCallScope(const GateCallScope&) = delete;
  GateCallScope& operator=(const GateCallScope&) = delete;
};

// The request and response types of a unary method of the service (only
// for decltype).
template <typename Request, typename Response>
std::pair<Request, Response> MethodTypes(grpc::Status (Base::*)(grpc::ServerContext*,
                                                                const Request*, Response*));

// Refused only when the token holds exactly `limit` already.
grpc::Status TokenLimitError(const Principal& principal, const char* what, int limit,
                             const char* flag, const char* advice) {
  return GrpcError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                   "token '" + principal.name + "' already has " + std::to_string(limit) + " " +
                       what + ", the most one token may have (" + flag + " " +
                       std::to_string(limit) + "); nothing was done; " + advice,
                   reason::kTokenLimit);
}

// The one line a refused call gets (RunHandler writes the others); the
// request was not decoded, so no cell.
void LogRefused(const char* method, const grpc::ServerContextBase& context, const TokenEntry* token,
                const grpc::Status& status, std::chrono::steady_clock::time_point start) {
  const auto& server_context = static_cast<const grpc::ServerContext&>(context);
  const std::string token_name = token != nullptr ? token->principal.name : "";
  const std::string actor = token != nullptr ? token_name : Actor(&server_context);
  const std::string peer = server_context.peer();
  const std::string message = status.error_message();
  CallRecord record;
  record.method = method;
  record.code = handclasp::StatusCodeName(static_cast<handclasp::StatusCode>(status.error_code()));
  record.duration_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  record.actor = actor;
  record.token_name = token_name;
  record.peer = peer;
  record.message = message;
  LogCall(
      status.error_code() == grpc::StatusCode::INTERNAL ? spdlog::level::err : spdlog::level::info,
      record);
}

// Admits the call from its metadata: with tokens, authenticates it and takes
// one of its token's call slots.
grpc::Status Admit(const TokenStore* tokens, TokenLimits* limits,
                   const grpc::ServerContextBase& context, GateCall* call) {
  call->context = &context;
  if (tokens == nullptr) return grpc::Status::OK;
  if (auto s = Authenticate(*tokens, context, &call->token); !s.ok()) return s;
  call->limits = limits;
  if (limits != nullptr &&
      !limits->TryTake(TokenLimits::Kind::kCall, call->token->sha256_hex, &call->call_slot)) {
    return TokenLimitError(
        call->token->principal, "calls in progress", limits->max_calls_per_token(),
        kMaxCallsPerTokenFlag,
        "retry when one of them has finished (watch streams count as calls), or give this "
        "client a token of its own");
  }
  return grpc::Status::OK;
}

// Wraps the generated handler of one method: Deserialize keeps the bytes,
// RunHandler admits the call and only then lets the generated handler decode
// them and run the method.
class GatedHandler final : public MethodHandler {
 public:
  GatedHandler(const char* path, std::unique_ptr<MethodHandler> inner, const TokenStore* tokens,
               TokenLimits* limits)
      : path_(path),
        method_(std::string(path).substr(std::string(path).rfind('/') + 1)),
        inner_(std::move(inner)),
        tokens_(tokens),
        limits_(limits) {}

  // The request is the byte buffer itself (owned from here on, nullptr when
  // the client sent no message): nothing is decoded before the gate.
  void* Deserialize(grpc_call* /*call*/, grpc_byte_buffer* req, grpc::Status* status,
                    void** /*handler_data*/) override {
    *status = grpc::Status::OK;
    return req;
  }

  void RunHandler(const HandlerParameter& param) override {
    const auto start = std::chrono::steady_clock::now();
    auto* bytes = static_cast<grpc_byte_buffer*>(param.request);
    GateCall call;
    grpc::Status status = param.status;
    if (status.ok()) {
      try {
        status = Admit(tokens_, limits_, *param.server_context, &call);
      } catch (const std::exception& e) {
        status = GrpcError(grpc::StatusCode::INTERNAL, std::string("internal error: ") + e.what(),
                           reason::kInternal);
      }
    }
    if (!status.ok()) {
      if (bytes != nullptr) grpc_byte_buffer_destroy(bytes);
      LogRefused(method_.c_str(), *param.server_context, call.token, status, start);
      Answer(param, nullptr, status);
      return;
    }
    // Admitted: decode (the generated handler's own Deserialize consumes the
    // buffer, and fails with INTERNAL "No payload" on nullptr).
    grpc::Status decoded;
    void* request = inner_->Deserialize(param.call->call(), bytes, &decoded, nullptr);
    if (!decoded.ok()) {
      // What ParseErrorInterceptor answers for the methods gRPC decodes
      // itself (health, reflection): the same bytes get the same answer
      // whichever path decoded them.
      Answer(param, nullptr, UndecodableRequest(path_, param.server_context->peer()));
      return;
    }
    GateCallScope scope(&call);
    Answer(param, request, grpc::Status::OK);
    // call.call_slot is released here, after the answer was sent.
  }

 private:
  void Answer(const HandlerParameter& param, void* request, const grpc::Status& status) {
    inner_->RunHandler(HandlerParameter(param.call, param.server_context, request, status,
                                        param.internal_data, param.call_requester));
  }

  const std::string path_;    // "/handclasp.v1.HandclaspService/GetCell"
  const std::string method_;  // "GetCell"
  const std::unique_ptr<MethodHandler> inner_;
  const TokenStore* const tokens_;
  TokenLimits* const limits_;
};

}  // namespace

GatedHandclaspService::GatedHandclaspService(HandclaspServiceImpl* impl, const TokenStore* tokens,
                                             TokenLimits* limits) {
  Base* service = impl;
  std::set<std::string> routed;
  const auto add = [&](const char* path, RpcMethod::RpcType type, MethodHandler* inner) {
    routed.insert(std::string(path).substr(std::string(path).rfind('/') + 1));
    AddMethod(new RpcServiceMethod(
        path, type, new GatedHandler(path, std::unique_ptr<MethodHandler>(inner), tokens, limits)));
  };
  const auto unary = [&](const char* path, auto method) {
    using Traits = decltype(MethodTypes(method));
    using Request = typename Traits::first_type;
    using Response = typename Traits::second_type;
    add(path, RpcMethod::NORMAL_RPC,
        new grpc::internal::RpcMethodHandler<Base, Request, Response>(
            [method](Base* s, grpc::ServerContext* context, const Request* request,
                     Response* response) { return (s->*method)(context, request, response); },
            service));
  };
#define HANDCLASP_UNARY(name) unary("/handclasp.v1.HandclaspService/" #name, &Base::name)
  HANDCLASP_UNARY(CreateCell);
  HANDCLASP_UNARY(GetCell);
  HANDCLASP_UNARY(ListCells);
  HANDCLASP_UNARY(CreateSession);
  HANDCLASP_UNARY(GetSession);
  HANDCLASP_UNARY(ListSessions);
  HANDCLASP_UNARY(CloseSession);
  HANDCLASP_UNARY(AddPoints);
  HANDCLASP_UNARY(ListPoints);
  HANDCLASP_UNARY(ExcludePoint);
  HANDCLASP_UNARY(SolveSession);
  HANDCLASP_UNARY(ListCalibrations);
  HANDCLASP_UNARY(GetCalibration);
  HANDCLASP_UNARY(ActivateCalibration);
  HANDCLASP_UNARY(RejectCalibration);
  HANDCLASP_UNARY(CompareCalibrations);
  HANDCLASP_UNARY(ListAuditEvents);
#undef HANDCLASP_UNARY
  add("/handclasp.v1.HandclaspService/WatchCalibrations", RpcMethod::SERVER_STREAMING,
      new grpc::internal::ServerStreamingHandler<Base, v1::WatchCalibrationsRequest,
                                                 v1::ActivationEvent>(
          [](Base* s, grpc::ServerContext* context, const v1::WatchCalibrationsRequest* request,
             grpc::ServerWriter<v1::ActivationEvent>* writer) {
            return s->WatchCalibrations(context, request, writer);
          },
          service));

  // Every method of the .proto must be routed here, or it would answer
  // UNIMPLEMENTED: checked at start, so that a forgotten one fails every test.
  const google::protobuf::ServiceDescriptor* descriptor =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(kServiceFullName);
  if (descriptor == nullptr)
    throw std::logic_error("no descriptor of handclasp.v1.HandclaspService");
  for (int i = 0; i < descriptor->method_count(); ++i) {
    if (routed.count(descriptor->method(i)->name()) == 0) {
      throw std::logic_error("server/call_gate.cc does not route the method " +
                             descriptor->method(i)->full_name() + "; add it there");
    }
  }
}

bool AuthenticatedByGate(const grpc::ServerContextBase& context, const Principal** principal) {
  const GateCall* call = t_gate_call;
  if (call == nullptr || call->context != &context || call->token == nullptr) return false;
  *principal = &call->token->principal;
  return true;
}

grpc::Status TakeTokenWatchSlot(const grpc::ServerContextBase& context, TokenLimits::Slot* slot) {
  const GateCall* call = t_gate_call;
  if (call == nullptr || call->context != &context || call->token == nullptr ||
      call->limits == nullptr) {
    return grpc::Status::OK;
  }
  TokenLimits& limits = *call->limits;
  if (limits.TryTake(TokenLimits::Kind::kWatch, call->token->sha256_hex, slot)) {
    return grpc::Status::OK;
  }
  return TokenLimitError(call->token->principal, "watch streams open",
                         limits.max_watches_per_token(), kMaxWatchesPerTokenFlag,
                         "close one, or poll ListCalibrations instead");
}

}  // namespace handclasp::server
