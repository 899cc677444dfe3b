// A failed service call -> a message on stderr and the `handclasp` exit
// status (exit_codes.h), in one place.
#pragma once

#include <string>

#include "client/cli/global_options.h"
#include "core/status.h"

namespace handclasp::cli {

// Prints "handclasp: error: <what>: <message> (<CODE>)", with a hint for an
// unreachable or slow server, and returns ExitCodeFor(status.code()).
// The message in the CLI user's terms (InCliTerms).
int ReportServiceError(const std::string& what, const Status& status, const GlobalOptions& global);

// The server names the request's fields (options.prior_sigma_mm, ...); a CLI
// user sets them with flags. This rewrites each field the CLI has a flag for
// to that flag (--sigma-mm, --tilt-sigma-deg, --tilt-deg, --method,
// --estimate-tools K, --tool-sigma-mm); for server errors and the warnings
// of stored calibrations.
std::string InCliTerms(const std::string& text);

}  // namespace handclasp::cli
