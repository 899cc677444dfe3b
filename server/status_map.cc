#include "server/status_map.h"

#include <string>
#include <string_view>
#include <utility>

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
  static constexpr std::pair<std::string_view, std::string_view> kFlags[] = {
      {"--tilt-sigma-deg", "options.tilt_sigma_deg"},
      {"--method optimal", "options.estimator OPTIMAL"},
      {"--mount general", "the session's robot1_mount and robot2_mount \"unknown\""},
      {"--sigma-mm", "options.prior_sigma_mm"},
      {"--tilt-deg", "options.tilt_deg_override"},
      {"--method", "options.estimator"},
  };
  if (text.find("--") == std::string::npos) return text;
  std::string out;
  out.reserve(text.size() + 32);
  for (size_t i = 0; i < text.size();) {
    bool replaced = false;
    for (const auto& [flag, field] : kFlags) {
      if (text.compare(i, flag.size(), flag) == 0) {
        out.append(field);
        i += flag.size();
        replaced = true;
        break;
      }
    }
    if (!replaced) out += text[i++];
  }
  return out;
}

}  // namespace handclasp::server
