#include "server/status_map.h"

namespace handclasp::server {

grpc::Status ToGrpcStatus(const handclasp::Status& core_status) {
  switch (core_status.code()) {
    case handclasp::StatusCode::kOk:
      return grpc::Status::OK;
    case handclasp::StatusCode::kInvalidArgument:
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, core_status.message());
    case handclasp::StatusCode::kFailedPrecondition:
      return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, core_status.message());
    case handclasp::StatusCode::kInternal:
      break;
  }
  return grpc::Status(grpc::StatusCode::INTERNAL,
                      "internal error in the calibration core: " + core_status.message());
}

grpc::Status ToGrpcStatus(const db::Error& db_error) {
  grpc::StatusCode code = grpc::StatusCode::INTERNAL;
  switch (db_error.code) {
    case db::ErrorCode::kNotFound:
      code = grpc::StatusCode::NOT_FOUND;
      break;
    case db::ErrorCode::kAlreadyExists:
      code = grpc::StatusCode::ALREADY_EXISTS;
      break;
    case db::ErrorCode::kFailedPrecondition:
      code = grpc::StatusCode::FAILED_PRECONDITION;
      break;
    case db::ErrorCode::kInvalidArgument:
      code = grpc::StatusCode::INVALID_ARGUMENT;
      break;
    case db::ErrorCode::kUnavailable:
      code = grpc::StatusCode::UNAVAILABLE;
      break;
    case db::ErrorCode::kResourceExhausted:
      code = grpc::StatusCode::RESOURCE_EXHAUSTED;
      break;
    case db::ErrorCode::kDataLoss:
      code = grpc::StatusCode::DATA_LOSS;
      break;
    case db::ErrorCode::kInternal:
      code = grpc::StatusCode::INTERNAL;
      break;
  }
  return grpc::Status(code, db_error.message);
}

}  // namespace handclasp::server
