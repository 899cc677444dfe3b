#include "server/parse_error_interceptor.h"

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include <string>

namespace handclasp::server {
namespace {

using grpc::experimental::InterceptionHookPoints;

class ParseErrorInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit ParseErrorInterceptor(grpc::experimental::ServerRpcInfo* info) : info_(info) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::POST_RECV_MESSAGE) &&
        methods->GetRecvMessage() == nullptr) {
      undecodable_ = true;
    }
    // Only gRPC's own INTERNAL for a message it could not parse: a call
    // refused before it was read (RESOURCE_EXHAUSTED when every thread of
    // --max-threads is busy) keeps its status.
    if (undecodable_ &&
        methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS) &&
        methods->GetSendStatus().error_code() == grpc::StatusCode::INTERNAL) {
      const std::string method = info_->method() != nullptr ? info_->method() : "?";
      const grpc::Status status(
          grpc::StatusCode::INVALID_ARGUMENT,
          "the request to " + method +
              " is not a valid message of that method: its bytes are not well-formed protobuf, "
              "or a string field is not valid UTF-8; nothing was done");
      spdlog::info("{} code=INVALID_ARGUMENT peer={} msg=\"undecodable request\"", method,
                   info_->server_context() != nullptr ? info_->server_context()->peer() : "-");
      methods->ModifySendStatus(status);
    }
    methods->Proceed();
  }

 private:
  grpc::experimental::ServerRpcInfo* info_;
  bool undecodable_ = false;
};

}  // namespace

grpc::experimental::Interceptor* ParseErrorInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  return new ParseErrorInterceptor(info);
}

}  // namespace handclasp::server
