#include "server/handler.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <exception>
#include <string>
#include <vector>

#include "core/status.h"
#include "server/auth.h"
#include "server/call_gate.h"
#include "server/log_format.h"
#include "server/status_map.h"
#include "server/validate.h"

namespace handclasp::server {
namespace {

using grpc::ServerContext;
using grpc::StatusCode;

constexpr const char* kActorKey = "x-handclasp-actor";

// The authenticated caller of the request this thread is running (set by
// RunHandler for the duration of the handler; handlers are synchronous), or null
// when the server runs without tokens.
thread_local const Principal* t_principal = nullptr;

struct PrincipalScope {
  explicit PrincipalScope(const Principal* p) { t_principal = p; }
  ~PrincipalScope() { t_principal = nullptr; }
  PrincipalScope(const PrincipalScope&) = delete;
  PrincipalScope& operator=(const PrincipalScope&) = delete;
};

// With tokens: authenticates the call (unless the gate did) and checks that
// its role may call `method` on the cells its request names, before the
// handler runs.
grpc::Status Admit(const char* method, const ServerContext& context, const TokenStore* tokens,
                   const Resources& resources, const Principal** principal) {
  *principal = nullptr;
  if (tokens == nullptr) return grpc::Status::OK;
  // Served through the gate, the call was authenticated from its metadata
  // before its request was decoded (call_gate.h); otherwise (a handler
  // called in-process) authenticate here.
  if (!AuthenticatedByGate(context, principal)) {
    if (auto s = Authenticate(*tokens, context, principal); !s.ok()) return s;
  }
  std::vector<std::string> cells;
  for (std::string_view r : resources) cells.push_back(CellOfResource(r));
  return Authorize(**principal, method, cells);
}

}  // namespace

grpc::Status RunHandler(const char* method, ServerContext* context, const TokenStore* tokens,
                        const std::function<Resources()>& resources_of,
                        const std::function<grpc::Status(std::string& cell)>& body) {
  const auto start = std::chrono::steady_clock::now();
  std::string cell;
  grpc::Status status;
  const Principal* principal = nullptr;
  try {
    const Resources resources = resources_of();
    status = Admit(method, *context, tokens, resources, &principal);
    if (status.ok()) {
      PrincipalScope scope(principal);
      status = body(cell);
    } else if (!resources.empty()) {
      cell = CellOfResource(resources.front());
    }
  } catch (const std::exception& e) {
    status = grpc::Status(StatusCode::INTERNAL, std::string("internal error: ") + e.what());
  } catch (...) {
    status = grpc::Status(StatusCode::INTERNAL, "internal error");
  }
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  const StatusCode code = status.error_code();
  const bool server_fault =
      code == StatusCode::INTERNAL || code == StatusCode::DATA_LOSS || code == StatusCode::UNKNOWN;
  const auto level = server_fault                      ? spdlog::level::err
                     : status.ok()                     ? spdlog::level::info
                     : code == StatusCode::UNAVAILABLE ? spdlog::level::warn
                                                       : spdlog::level::info;
  // The token's name only (never the token); without tokens the actor is the
  // unauthenticated x-handclasp-actor (Actor() outside the principal scope).
  const std::string token_name = principal != nullptr ? principal->name : "";
  const std::string actor = principal != nullptr ? principal->name : Actor(context);
  const std::string peer = context->peer();
  // grpc::Status::error_message() returns a copy: keep it alive while the
  // record views it.
  const std::string message = status.ok() ? std::string() : status.error_message();
  CallRecord record;
  record.method = method;
  record.cell = cell;
  record.code = handclasp::StatusCodeName(static_cast<handclasp::StatusCode>(code));
  record.duration_ms = ms;
  record.actor = actor;
  record.token_name = token_name;
  record.peer = peer;
  record.message = message;
  LogCall(level, record);
  return WithReason(status);
}

std::string Actor(const ServerContext* context) {
  if (t_principal != nullptr) return t_principal->name;
  const auto& md = context->client_metadata();
  const auto it = md.find(kActorKey);
  if (it == md.end()) return {};
  std::string actor(it->second.data(), it->second.size());
  if (actor.size() > kMaxShortText) actor.resize(kMaxShortText);
  return actor;
}

grpc::Status Cancelled() {
  return grpc::Status(StatusCode::CANCELLED,
                      "the call was cancelled or its deadline passed; nothing "
                      "was written");
}

}  // namespace handclasp::server
