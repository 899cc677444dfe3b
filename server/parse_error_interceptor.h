// A request whose bytes do not decode as the method's message (truncated or
// garbage protobuf, or a string field that is not valid UTF-8) never reaches
// a handler: gRPC answers INTERNAL with an empty message. This interceptor
// turns that answer into INVALID_ARGUMENT with a message a person can act
// on, and logs it, since the handler's log line is never written for it.
#pragma once

#include <grpcpp/support/server_interceptor.h>
#include <grpcpp/support/status.h>

#include <string>

namespace handclasp::server {

// The answer to a request of `method` whose bytes do not decode, logged with
// the caller's `peer`: INVALID_ARGUMENT, reason INVALID_FIELD. The one place
// of its wording, for this interceptor and for the gate (call_gate.h), which
// decodes the service's requests itself.
grpc::Status UndecodableRequest(const std::string& method, const std::string& peer);

class ParseErrorInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;
};

}  // namespace handclasp::server
