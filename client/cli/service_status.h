// gRPC status -> `handclasp` exit status (exit_codes.h), in one place.
#pragma once

#include <grpcpp/grpcpp.h>

#include <string>

#include "client/cli/global_options.h"

namespace handclasp::cli {

// INVALID_ARGUMENT, OUT_OF_RANGE -> 2; FAILED_PRECONDITION -> 3; NOT_FOUND -> 4;
// UNAVAILABLE, DEADLINE_EXCEEDED -> 5; UNAUTHENTICATED, PERMISSION_DENIED -> 6;
// everything else (ALREADY_EXISTS, INTERNAL, ...) -> 1.
int ExitCodeForGrpc(grpc::StatusCode code);

// Prints "handclasp: error: <what>: <message> (<CODE>)", with a hint for an
// unreachable or slow server, and returns ExitCodeForGrpc(status).
int ReportGrpcError(const std::string& what, const grpc::Status& status,
                    const GlobalOptions& global);

}  // namespace handclasp::cli
