// The gate every handclasp.v1.HandclaspService call passes before its request
// is decoded: authentication from the metadata alone and the per-token call
// limit (token_limits.h).
//
// Why here: gRPC's synchronous server decodes a unary or server-streaming
// request before anything of ours runs. Its server interceptors see
// POST_RECV_INITIAL_METADATA in the same batch as POST_RECV_MESSAGE, i.e.
// after the decode, and cannot answer a call themselves; an
// AuthMetadataProcessor runs earlier but cannot be set on
// InsecureServerCredentials in gRPC 1.51 (it asserts), which the server uses
// on loopback, and its answer carries no error details (no reason). So the
// service is registered through method handlers of our own: gRPC hands them
// the request's bytes undecoded (MethodHandler::Deserialize keeps them), the
// gate checks the metadata, and only an admitted call's bytes are decoded,
// by the generated handler, which then runs the handler as before. A call
// with no or an unknown token, or one over its token's limit, costs the
// receive of its bytes but never their decode, whatever their size, and
// works the same with and without TLS.
//
// The per-method authorization (role, cells) needs the decoded request and
// stays in RunHandler (handler.h), which takes the principal the gate found
// instead of hashing the token again.
#pragma once

#include <grpcpp/grpcpp.h>
#include <grpcpp/impl/service_type.h>

#include "server/token_limits.h"

namespace handclasp::server {

class HandclaspServiceImpl;  // service.h
class TokenStore;            // auth.h
struct Principal;            // auth.h

// What handclaspd registers instead of `impl` itself: the same methods, each
// behind the gate. `tokens` null: no authentication (and no per-token
// limits); `limits` null: no per-token limits. All three must outlive it.
// Throws std::logic_error when the proto's service has a method this class
// does not route (a method added to the .proto but not here).
class GatedHandclaspService final : public grpc::Service {
 public:
  GatedHandclaspService(HandclaspServiceImpl* impl, const TokenStore* tokens, TokenLimits* limits);
};

// For RunHandler: true, with *principal, when this thread serves `context`
// through the gate with tokens on; false otherwise (no tokens, or a handler
// called directly, as the in-process tests do: then RunHandler
// authenticates itself).
bool AuthenticatedByGate(const grpc::ServerContextBase& context, const Principal** principal);

// For WatchCalibrations: takes one of the calling token's watch-stream
// slots (--max-watches-per-token) for as long as `slot` holds it. OK and no
// slot without tokens or limits; RESOURCE_EXHAUSTED with reason TOKEN_LIMIT
// when the token already holds its limit.
grpc::Status TakeTokenWatchSlot(const grpc::ServerContextBase& context, TokenLimits::Slot* slot);

// The per-token limits' flags, named in the answers.
inline constexpr const char* kMaxCallsPerTokenFlag = "--max-calls-per-token";
inline constexpr const char* kMaxWatchesPerTokenFlag = "--max-watches-per-token";

}  // namespace handclasp::server
