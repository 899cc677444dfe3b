#include "server/status_map.h"

#include <string>

#include "core/text_terms.h"
#include "proto/error_info.h"

namespace handclasp::server {

// gRPC's numbering is the contract of handclasp::StatusCode; these pin it.
static_assert(static_cast<int>(StatusCode::kInvalidArgument) == grpc::StatusCode::INVALID_ARGUMENT);
static_assert(static_cast<int>(StatusCode::kFailedPrecondition) ==
              grpc::StatusCode::FAILED_PRECONDITION);
static_assert(static_cast<int>(StatusCode::kUnavailable) == grpc::StatusCode::UNAVAILABLE);
static_assert(static_cast<int>(StatusCode::kUnauthenticated) == grpc::StatusCode::UNAUTHENTICATED);
static_assert(static_cast<int>(StatusCode::kDataLoss) == grpc::StatusCode::DATA_LOSS);

grpc::Status ToGrpcStatus(const handclasp::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  const int code = static_cast<int>(status.code());
  if (code <= 0 || code > grpc::StatusCode::UNAUTHENTICATED) {
    return GrpcError(grpc::StatusCode::INTERNAL,
                     "unknown status code " + std::to_string(code) + ": " + status.message(),
                     reason::kInternal);
  }
  const std::string& named = status.reason();
  return GrpcError(static_cast<grpc::StatusCode>(code), InApiTerms(status.message()),
                   named.empty() ? reason::DefaultReason(code) : named.c_str());
}

grpc::Status GrpcError(grpc::StatusCode code, const std::string& message, const char* reason) {
  rpc::ErrorInfo info;
  info.reason = reason;
  info.domain = reason::kErrorDomain;
  return grpc::Status(code, message, rpc::EncodeErrorDetails(code, message, info));
}

grpc::Status WithReason(const grpc::Status& status) {
  if (status.ok() || !status.error_details().empty()) return status;
  return GrpcError(status.error_code(), status.error_message(),
                   reason::DefaultReason(status.error_code()));
}

std::string InApiTerms(const std::string& text) {
  // Longest first, so that "--tilt-sigma-deg" is not read as "--tilt-...".
  static constexpr TermPair kFlags[] = {
      {"--tilt-sigma-deg", "options.tilt_sigma_deg"},
      {"--method optimal", "options.estimator OPTIMAL"},
      {"--mount general", "the session's robot1_mount and robot2_mount \"unknown\""},
      {"--sigma-mm", "options.prior_sigma_mm"},
      {"--tilt-deg", "options.tilt_deg_override"},
      {"--method", "options.estimator"},
  };
  if (text.find("--") == std::string::npos) return text;
  return ReplaceTerms(text, kFlags);
}

}  // namespace handclasp::server
