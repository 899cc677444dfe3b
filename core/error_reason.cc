#include "core/error_reason.h"

#include "core/status.h"

namespace handclasp::reason {

const char* DefaultReason(int grpc_code) {
  switch (static_cast<StatusCode>(grpc_code)) {
    case StatusCode::kOk:
      return "";
    case StatusCode::kCancelled:
      return kCancelled;
    case StatusCode::kInvalidArgument:
    case StatusCode::kOutOfRange:
      return kInvalidField;
    case StatusCode::kDeadlineExceeded:
      return kDeadlineExceeded;
    case StatusCode::kNotFound:
      return kNotFound;
    case StatusCode::kAlreadyExists:
      return kAlreadyExists;
    case StatusCode::kPermissionDenied:
      return kPermissionDenied;
    case StatusCode::kResourceExhausted:
      return kServerOverloaded;
    case StatusCode::kFailedPrecondition:
      return kFailedPrecondition;
    case StatusCode::kAborted:
      return kAborted;
    case StatusCode::kUnimplemented:
      return kUnimplemented;
    case StatusCode::kUnavailable:
      return kStoreUnavailable;
    case StatusCode::kDataLoss:
      return kDataLoss;
    case StatusCode::kUnauthenticated:
      return kUnauthenticated;
    case StatusCode::kInternal:
    case StatusCode::kUnknown:
      return kInternal;
  }
  return kInternal;  // a number outside gRPC's table
}

}  // namespace handclasp::reason
