// Exit statuses of the `handclasp` program, one table for every subcommand,
// so that scripts (the recalibration job) can branch on them.
#pragma once

#include "core/status.h"

namespace handclasp::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitOther = 1;               // internal error, anything else
inline constexpr int kExitInvalidArgument = 2;     // bad flags, bad input file
inline constexpr int kExitFailedPrecondition = 3;  // valid input, cannot be solved
inline constexpr int kExitNotFound = 4;
inline constexpr int kExitUnavailable = 5;       // server unreachable; retry
inline constexpr int kExitPermissionDenied = 6;  // also unauthenticated
inline constexpr int kExitLimitFailed = 10;      // reserved: recalibration limit

// Exit status for a status of the core, the client library or the CLI:
// INVALID_ARGUMENT, OUT_OF_RANGE -> 2; FAILED_PRECONDITION -> 3; NOT_FOUND -> 4;
// UNAVAILABLE, DEADLINE_EXCEEDED -> 5; UNAUTHENTICATED, PERMISSION_DENIED -> 6;
// everything else (ALREADY_EXISTS, INTERNAL, ...) -> 1.
inline int ExitCodeFor(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return kExitOk;
    case StatusCode::kInvalidArgument:
    case StatusCode::kOutOfRange:
      return kExitInvalidArgument;
    case StatusCode::kFailedPrecondition:
      return kExitFailedPrecondition;
    case StatusCode::kNotFound:
      return kExitNotFound;
    case StatusCode::kUnavailable:
    case StatusCode::kDeadlineExceeded:
      return kExitUnavailable;
    case StatusCode::kUnauthenticated:
    case StatusCode::kPermissionDenied:
      return kExitPermissionDenied;
    default:
      return kExitOther;
  }
}

}  // namespace handclasp::cli
