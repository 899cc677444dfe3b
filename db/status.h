// Error values for the store. The store never throws: every public function
// returns a Result<T> (or Result<void>), and the server maps ErrorCode to a
// gRPC status code in one place (the mapping is one-to-one by name).
#pragma once

#include <optional>
#include <string>
#include <utility>

namespace handclasp::db {

// The canonical codes the store can produce (DESIGN.md, "Errors").
enum class ErrorCode {
  kNotFound,            // the cell, session, point or version does not exist
  kAlreadyExists,       // unique id taken; already active / rejected / excluded
  kFailedPrecondition,  // state forbids it: session closed, version rejected
  kInvalidArgument,     // malformed input: bad id, NaN, bad JSON, bad token
  kUnavailable,         // retry can fix it: SQLITE_BUSY / SQLITE_LOCKED, I/O
  kResourceExhausted,   // disk full (SQLITE_FULL), out of memory
  kDataLoss,            // SQLITE_CORRUPT / SQLITE_NOTADB: the file is damaged
  kInternal,            // a bug, a misuse of SQLite, or an unexpected code
};

// "NOT_FOUND", "ALREADY_EXISTS", ... (the gRPC spelling).
const char* ErrorCodeName(ErrorCode code);

struct Error {
  ErrorCode code = ErrorCode::kInternal;
  // Short, specific, actionable; includes sqlite3_errmsg() text when SQLite
  // reported the failure.
  std::string message;
  // The extended SQLite result code behind the error, 0 when the store itself
  // decided (validation, state rules). For logs and tests.
  int sqlite_code = 0;

  // "NOT_FOUND: cells/c1/calibrations/7 does not exist"
  std::string ToString() const;
};

inline Error MakeError(ErrorCode code, std::string message) {
  return Error{code, std::move(message), 0};
}

// A value or the error why there is none. Precondition for value(): ok().
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Error error) : error_(std::move(error)) {}  // NOLINT

  bool ok() const { return value_.has_value(); }
  // Precondition: !ok().
  const Error& error() const { return error_; }
  ErrorCode code() const { return error_.code; }

  const T& value() const& { return *value_; }
  T& value() & { return *value_; }
  T&& value() && { return std::move(*value_); }
  const T& operator*() const& { return *value_; }
  T& operator*() & { return *value_; }
  const T* operator->() const { return &*value_; }
  T* operator->() { return &*value_; }

 private:
  std::optional<T> value_;
  Error error_;
};

template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(Error error) : ok_(false), error_(std::move(error)) {}  // NOLINT

  bool ok() const { return ok_; }
  const Error& error() const { return error_; }
  ErrorCode code() const { return error_.code; }

 private:
  bool ok_ = true;
  Error error_;
};

using Status = Result<void>;

inline Status OkStatus() { return Status(); }

}  // namespace handclasp::db
