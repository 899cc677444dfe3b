#include "server/parse_error_interceptor.h"

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include <string>

#include "server/status_map.h"

// Under ThreadSanitizer (deploy/tsan.sh): gRPC creates the interceptor on one
// of its threads and runs the call's batches, and at last deletes it, on
// others, one after the other; the hand-over is inside libgrpc++, which is not
// instrumented, so TSan cannot see it and reports the object's fields as
// raced. These annotations state that hand-over (release when a batch is
// done, acquire when the next starts); they compile to nothing otherwise.
#if defined(__has_feature)
#if __has_feature(thread_sanitizer)
#include <sanitizer/tsan_interface.h>
#define HANDCLASP_HANDED_OVER(object) __tsan_release(object)
#define HANDCLASP_TAKEN_OVER(object) __tsan_acquire(object)
#endif
#endif
#ifndef HANDCLASP_HANDED_OVER
#define HANDCLASP_HANDED_OVER(object) (void)(object)
#define HANDCLASP_TAKEN_OVER(object) (void)(object)
#endif

namespace handclasp::server {
namespace {

using grpc::experimental::InterceptionHookPoints;

class ParseErrorInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit ParseErrorInterceptor(grpc::experimental::ServerRpcInfo* info) : info_(info) {
    HANDCLASP_HANDED_OVER(this);
  }
  ~ParseErrorInterceptor() override { HANDCLASP_TAKEN_OVER(this); }
  ParseErrorInterceptor(const ParseErrorInterceptor&) = delete;
  ParseErrorInterceptor& operator=(const ParseErrorInterceptor&) = delete;

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    HANDCLASP_TAKEN_OVER(this);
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
      methods->ModifySendStatus(UndecodableRequest(
          info_->method() != nullptr ? info_->method() : "?",
          info_->server_context() != nullptr ? info_->server_context()->peer() : "-"));
    }
    HANDCLASP_HANDED_OVER(this);
    methods->Proceed();
  }

 private:
  grpc::experimental::ServerRpcInfo* info_;
  bool undecodable_ = false;
};

}  // namespace

grpc::Status UndecodableRequest(const std::string& method, const std::string& peer) {
  spdlog::info("{} code=INVALID_ARGUMENT peer={} msg=\"undecodable request\"", method, peer);
  return GrpcError(grpc::StatusCode::INVALID_ARGUMENT,
                   "the request to " + method +
                       " is not a valid message of that method: its bytes are not well-formed "
                       "protobuf, or a string field is not valid UTF-8; nothing was done",
                   reason::kInvalidField);
}

grpc::experimental::Interceptor* ParseErrorInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  return new ParseErrorInterceptor(info);
}

}  // namespace handclasp::server
