// The one place where the project's Status (core/status.h), made by the core,
// the store and the handlers, becomes a grpc::Status. The codes are gRPC's
// canonical codes with gRPC's numbers, so the conversion keeps code and
// message as they are.
#pragma once

#include <grpcpp/support/status.h>

#include <string>

#include "core/status.h"

namespace handclasp::server {

grpc::Status ToGrpcStatus(const handclasp::Status& status);

inline grpc::Status InvalidArgumentError(const std::string& message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, message);
}
inline grpc::Status FailedPreconditionError(const std::string& message) {
  return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, message);
}

}  // namespace handclasp::server
