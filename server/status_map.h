// The one place where domain errors (core, db) become gRPC statuses.
#pragma once

#include <grpcpp/support/status.h>

#include <string>

#include "core/status.h"
#include "db/status.h"

namespace handclasp::server {

grpc::Status ToGrpcStatus(const handclasp::Status& core_status);
grpc::Status ToGrpcStatus(const db::Error& db_error);

inline grpc::Status InvalidArgumentError(std::string message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, std::move(message));
}
inline grpc::Status FailedPreconditionError(std::string message) {
  return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, std::move(message));
}

}  // namespace handclasp::server
