// A failed service call -> a message on stderr and the `handclasp` exit
// status (exit_codes.h), in one place.
#pragma once

#include <string>

#include "client/cli/global_options.h"
#include "core/status.h"

namespace handclasp::cli {

// Prints "handclasp: error: <what>: <message> (<CODE>)", with a hint for an
// unreachable or slow server, and returns ExitCodeFor(status.code()).
int ReportServiceError(const std::string& what, const Status& status, const GlobalOptions& global);

}  // namespace handclasp::cli
