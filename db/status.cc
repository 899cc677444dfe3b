#include "db/status.h"

#include "db/store.h"

namespace handclasp::db {

const char* ErrorCodeName(ErrorCode code) {
  switch (code) {
    case ErrorCode::kNotFound:
      return "NOT_FOUND";
    case ErrorCode::kAlreadyExists:
      return "ALREADY_EXISTS";
    case ErrorCode::kFailedPrecondition:
      return "FAILED_PRECONDITION";
    case ErrorCode::kInvalidArgument:
      return "INVALID_ARGUMENT";
    case ErrorCode::kUnavailable:
      return "UNAVAILABLE";
    case ErrorCode::kResourceExhausted:
      return "RESOURCE_EXHAUSTED";
    case ErrorCode::kDataLoss:
      return "DATA_LOSS";
    case ErrorCode::kInternal:
      return "INTERNAL";
  }
  return "INTERNAL";
}

std::string Error::ToString() const {
  return std::string(ErrorCodeName(code)) + ": " + message;
}

const char* CalibrationStateName(CalibrationState state) {
  switch (state) {
    case CalibrationState::kCandidate:
      return "CANDIDATE";
    case CalibrationState::kActive:
      return "ACTIVE";
    case CalibrationState::kSuperseded:
      return "SUPERSEDED";
    case CalibrationState::kRejected:
      return "REJECTED";
  }
  return "UNKNOWN";
}

}  // namespace handclasp::db
