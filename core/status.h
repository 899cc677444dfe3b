// The project's one error type below the RPC layer. The core, the store and
// the client library return a Status or a StatusOr<T>; none of them throws or
// aborts on bad input. The codes are gRPC's canonical codes with gRPC's
// numbers, so the server converts a Status to a grpc::Status in exactly one
// place (server/status_map.cc) and the client library converts the other way
// in one place (client/lib/client.cc), with no table to keep in step.
//
// Besides the code and the message a Status carries optional detail that the
// layer that made it knows: the core's ErrorKind with the offending point and
// field, and the store engine's own result code behind a store error.
#pragma once

#include <optional>
#include <ostream>
#include <string>
#include <utility>

namespace handclasp {

// gRPC's canonical codes, same numbers (grpc::StatusCode, absl::StatusCode).
// How the project chooses among them: UNAVAILABLE "retry the same call",
// ABORTED "retry at a higher level", FAILED_PRECONDITION "fix the state
// first", RESOURCE_EXHAUSTED "a limit or the disk is full".
enum class StatusCode : int {
  kOk = 0,
  kCancelled = 1,
  kUnknown = 2,
  kInvalidArgument = 3,  // malformed input: NaN, out of range, unknown mount, bad id
  kDeadlineExceeded = 4,
  kNotFound = 5,       // the cell, session, point or version does not exist
  kAlreadyExists = 6,  // unique id taken; already active / rejected / excluded
  kPermissionDenied = 7,
  kResourceExhausted = 8,   // disk full, a size limit
  kFailedPrecondition = 9,  // valid input the state forbids, or that cannot be solved as asked
  kAborted = 10,
  kOutOfRange = 11,
  kUnimplemented = 12,
  kInternal = 13,     // a bug: an invariant did not hold
  kUnavailable = 14,  // retry can fix it: busy database, I/O, server away
  kDataLoss = 15,     // the database file is damaged
  kUnauthenticated = 16,
};

// "OK", "INVALID_ARGUMENT", ... (gRPC's spelling); "CODE_OUT_OF_RANGE" for a number
// outside the table. The only table of code names in the project.
const char* StatusCodeName(StatusCode code);
std::ostream& operator<<(std::ostream& os, StatusCode code);

// What exactly was wrong with a calibration input, so that callers and tests
// can tell the validation failures apart without parsing messages.
enum class ErrorKind {
  kNone = 0,
  kNonFinite,           // NaN or Inf in a coordinate
  kOutOfRange,          // coordinate beyond kMaxAbsCoordinate_mm
  kTooFewPoints,        // fewer rows than the model needs
  kCoincidentPoints,    // enough rows, too few distinct positions
  kDegenerateGeometry,  // positions do not determine the model's parameters
  kBadOption,           // an unknown model name, mount, tilt or method
};

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status Ok() { return Status(); }
  // A core error with its detail.
  static Status Error(StatusCode code, ErrorKind kind, std::string message, int row = -1,
                      std::string field = {}) {
    Status s(code, std::move(message));
    s.kind_ = kind;
    s.row_ = row;
    s.field_ = std::move(field);
    return s;
  }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "NOT_FOUND: cells/c1/calibrations/7 does not exist"; "OK" when ok().
  std::string ToString() const;

  // Core detail: the kind of input error, the zero-based index of the
  // offending point (-1 when no single point is) and the offending field
  // ("p1_x" ... "p2_z", empty when none is).
  ErrorKind kind() const { return kind_; }
  int row() const { return row_; }
  const std::string& field() const { return field_; }

  // Store detail: the database engine's own result code behind the error
  // (SQLite's extended result code), 0 when the store itself decided. For
  // logs and tests, never for control flow above the store.
  int engine_code() const { return engine_code_; }
  Status& set_engine_code(int code) & {
    engine_code_ = code;
    return *this;
  }
  Status&& set_engine_code(int code) && {
    engine_code_ = code;
    return std::move(*this);
  }

  // The machine-readable reason (core/error_reason.h: "SESSION_FULL",
  // "DISK_FULL", ...), empty when the layer that made the error named none.
  // Callers decide on it, never on the message; the server sends it as
  // google.rpc.ErrorInfo.reason and the client library reads it back.
  const std::string& reason() const { return reason_; }
  Status& set_reason(std::string reason) & {
    reason_ = std::move(reason);
    return *this;
  }
  Status&& set_reason(std::string reason) && {
    reason_ = std::move(reason);
    return std::move(*this);
  }

  // The same error with "context: " before the message.
  Status Annotated(const std::string& context) const {
    Status s = *this;
    s.message_ = context + ": " + message_;
    return s;
  }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
  ErrorKind kind_ = ErrorKind::kNone;
  int row_ = -1;
  std::string field_;
  int engine_code_ = 0;
  std::string reason_;
};

inline Status OkStatus() { return Status(); }

// One factory per code the project returns (absl's spelling).
inline Status InvalidArgumentError(std::string message) {
  return Status(StatusCode::kInvalidArgument, std::move(message));
}
inline Status NotFoundError(std::string message) {
  return Status(StatusCode::kNotFound, std::move(message));
}
inline Status AlreadyExistsError(std::string message) {
  return Status(StatusCode::kAlreadyExists, std::move(message));
}
inline Status FailedPreconditionError(std::string message) {
  return Status(StatusCode::kFailedPrecondition, std::move(message));
}
inline Status ResourceExhaustedError(std::string message) {
  return Status(StatusCode::kResourceExhausted, std::move(message));
}
inline Status UnavailableError(std::string message) {
  return Status(StatusCode::kUnavailable, std::move(message));
}
inline Status DataLossError(std::string message) {
  return Status(StatusCode::kDataLoss, std::move(message));
}
inline Status InternalError(std::string message) {
  return Status(StatusCode::kInternal, std::move(message));
}

// Core input errors with their detail.
inline Status InvalidArgument(ErrorKind kind, std::string message, int row = -1,
                              std::string field = {}) {
  return Status::Error(StatusCode::kInvalidArgument, kind, std::move(message), row,
                       std::move(field));
}
inline Status FailedPrecondition(ErrorKind kind, std::string message) {
  return Status::Error(StatusCode::kFailedPrecondition, kind, std::move(message));
}

// A value or the reason there is none. Precondition for value(): ok().
template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  // Precondition: !status.ok(); an OK status without a value becomes INTERNAL.
  StatusOr(Status status) : status_(std::move(status)) {  // NOLINT: implicit by design
    if (status_.ok()) status_ = Status(StatusCode::kInternal, "StatusOr made from an OK status");
  }

  bool ok() const { return status_.ok(); }
  const Status& status() const& { return status_; }
  Status status() && { return std::move(status_); }
  const T& value() const& { return *value_; }
  T& value() & { return *value_; }
  T&& value() && { return std::move(*value_); }
  const T& operator*() const& { return *value_; }
  T& operator*() & { return *value_; }
  T&& operator*() && { return std::move(*value_); }
  const T* operator->() const { return &*value_; }
  T* operator->() { return &*value_; }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace handclasp
