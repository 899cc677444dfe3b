// A request whose bytes do not decode as the method's message (truncated or
// garbage protobuf, or a string field that is not valid UTF-8) never reaches
// a handler: gRPC answers INTERNAL with an empty message. This interceptor
// turns that answer into INVALID_ARGUMENT with a message a person can act
// on, and logs it, since the handler's log line is never written for it.
#pragma once

#include <grpcpp/support/server_interceptor.h>

namespace handclasp::server {

class ParseErrorInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;
};

}  // namespace handclasp::server
