#include "server/status_map.h"

#include <string>

#include "core/text_terms.h"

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
    return grpc::Status(grpc::StatusCode::INTERNAL,
                        "unknown status code " + std::to_string(code) + ": " + status.message());
  }
  return grpc::Status(static_cast<grpc::StatusCode>(code), InApiTerms(status.message()));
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
