// The machine-readable reasons of handclasp's errors (Status::reason(), on
// the wire google.rpc.ErrorInfo.reason with domain kErrorDomain). A reason
// says what exactly went wrong, more finely than the gRPC code, so a caller
// can decide what to do without reading the message: RESOURCE_EXHAUSTED is
// SESSION_FULL (open a new session; retrying never helps) or DISK_FULL (the
// operator frees space; retrying later does). Reasons are part of the API:
// once published, a reason keeps its spelling and its meaning.
#pragma once

namespace handclasp::reason {

inline constexpr const char* kErrorDomain = "handclasp.v1";

// The request itself is wrong; the same request always fails.
inline constexpr const char* kInvalidField = "INVALID_FIELD";         // a field's value
inline constexpr const char* kRequestIdReused = "REQUEST_ID_REUSED";  // other content
inline constexpr const char* kNotFound = "NOT_FOUND";                 // cell, session, ...
inline constexpr const char* kAlreadyExists = "ALREADY_EXISTS";       // the id is taken
// The state forbids it; only a change of state (by a person) helps.
inline constexpr const char* kSessionFull = "SESSION_FULL";      // the points-per-session limit
inline constexpr const char* kSessionClosed = "SESSION_CLOSED";  // points go to an open session
inline constexpr const char* kFailedPrecondition = "FAILED_PRECONDITION";  // other state
inline constexpr const char* kPermissionDenied = "PERMISSION_DENIED";      // role or cells
// Transient: the same request may succeed later.
inline constexpr const char* kDiskFull = "DISK_FULL";                  // the store's volume
inline constexpr const char* kStoreUnavailable = "STORE_UNAVAILABLE";  // I/O, busy, locked
inline constexpr const char* kServerOverloaded = "SERVER_OVERLOADED";  // a server-wide limit
inline constexpr const char* kTokenLimit = "TOKEN_LIMIT";              // this token's share
inline constexpr const char* kUnauthenticated = "UNAUTHENTICATED";     // no or unknown token
inline constexpr const char* kCancelled = "CANCELLED";                 // by the caller
inline constexpr const char* kDeadlineExceeded = "DEADLINE_EXCEEDED";  // the call's deadline
inline constexpr const char* kAborted = "ABORTED";                     // retry the whole step
inline constexpr const char* kUnimplemented = "UNIMPLEMENTED";         // an older server
// The server's or the database's fault.
inline constexpr const char* kDataLoss = "DATA_LOSS";  // the database is damaged
inline constexpr const char* kInternal = "INTERNAL";   // a bug

// The reason the server sends for an error whose maker named none: one per
// gRPC code (RESOURCE_EXHAUSTED: SERVER_OVERLOADED, the limits that are not
// the request's own fault; SESSION_FULL and DISK_FULL are always named).
const char* DefaultReason(int grpc_code);

}  // namespace handclasp::reason
