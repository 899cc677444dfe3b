// Error values for the calibration core. The core never throws and never
// aborts on bad input: every public entry point returns a Status or a
// StatusOr<T>, and the callers (CLI, server) map the code to an exit status or
// a gRPC status in one place.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace handclasp {

// Mirrors the canonical codes the service uses (DESIGN.md, "Errors").
enum class StatusCode {
  kOk = 0,
  kInvalidArgument,     // malformed input: NaN, out of range, unknown mount
  kFailedPrecondition,  // valid input that cannot be solved as asked
  kInternal,            // a bug: an invariant of the core did not hold
};

// What exactly was wrong, so that callers and tests can tell the validation
// failures apart without parsing messages.
enum class ErrorKind {
  kNone = 0,
  kNonFinite,           // NaN or Inf in a coordinate
  kOutOfRange,          // coordinate beyond kMaxAbsCoordinate_mm
  kTooFewPoints,        // fewer rows than the model needs
  kCoincidentPoints,    // enough rows, too few distinct positions
  kDegenerateGeometry,  // positions do not determine the model's parameters
  kBadOption,           // an unknown model name, mount, tilt or method
};

class Status {
 public:
  Status() = default;
  static Status Ok() { return Status(); }
  static Status Error(StatusCode code, ErrorKind kind, std::string message, int row = -1,
                      std::string field = {}) {
    Status s;
    s.code_ = code;
    s.kind_ = kind;
    s.message_ = std::move(message);
    s.row_ = row;
    s.field_ = std::move(field);
    return s;
  }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  ErrorKind kind() const { return kind_; }
  const std::string& message() const { return message_; }
  // Zero-based index of the offending point, or -1 when no single point is.
  int row() const { return row_; }
  // Name of the offending field ("p1_x" ... "p2_z"), empty when none is.
  const std::string& field() const { return field_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  ErrorKind kind_ = ErrorKind::kNone;
  std::string message_;
  int row_ = -1;
  std::string field_;
};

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
class StatusOr {
 public:
  StatusOr(T value) : value_(std::move(value)) {}          // NOLINT: implicit by design
  StatusOr(Status status) : status_(std::move(status)) {}  // NOLINT

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }
  const T& value() const& { return *value_; }
  T& value() & { return *value_; }
  T&& value() && { return std::move(*value_); }
  const T& operator*() const& { return *value_; }
  T& operator*() & { return *value_; }
  const T* operator->() const { return &*value_; }
  T* operator->() { return &*value_; }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace handclasp
