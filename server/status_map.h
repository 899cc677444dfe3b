// The one place where the project's Status (core/status.h), made by the core,
// the store and the handlers, becomes a grpc::Status. The codes are gRPC's
// canonical codes with gRPC's numbers, so the conversion keeps the code; the
// message is put in the API's terms (InApiTerms). Every error the server
// returns carries a machine-readable reason (core/error_reason.h) as a
// google.rpc.ErrorInfo in the status's error details (proto/error_info.h):
// the one its maker named, else the default of its code.
#pragma once

#include <grpcpp/support/status.h>

#include <string>

#include "core/error_reason.h"
#include "core/status.h"

namespace handclasp::server {

grpc::Status ToGrpcStatus(const handclasp::Status& status);

// An error made in the server layer with its reason (core/error_reason.h).
grpc::Status GrpcError(grpc::StatusCode code, const std::string& message, const char* reason);

// `status` as is when it is OK or already carries error details; else the
// same code and message with the default reason of its code. RunHandler
// applies it to every answer, so no error leaves without a reason.
grpc::Status WithReason(const grpc::Status& status);

// The core speaks to the CLI user first, so its messages and warnings name
// options by their flags (--sigma-mm, --tilt-sigma-deg, --tilt-deg,
// --method, --mount general). An API caller sets fields, not flags: this
// rewrites each flag to the SolveSessionRequest field that does the same
// (options.prior_sigma_mm, options.tilt_sigma_deg, options.tilt_deg_override,
// options.estimator, the session's robot1_mount/robot2_mount). Used for every
// error the server returns from the core and for the warnings it stores.
std::string InApiTerms(const std::string& text);

inline grpc::Status InvalidArgumentError(const std::string& message) {
  return GrpcError(grpc::StatusCode::INVALID_ARGUMENT, message, reason::kInvalidField);
}
inline grpc::Status FailedPreconditionError(const std::string& message) {
  return GrpcError(grpc::StatusCode::FAILED_PRECONDITION, message, reason::kFailedPrecondition);
}

}  // namespace handclasp::server
