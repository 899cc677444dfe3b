#include "client/cli/service_status.h"

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"

namespace handclasp::cli {

int ReportServiceError(const std::string& what, const Status& status, const GlobalOptions& global) {
  std::string message = what + ": " + status.message() + " (" + StatusCodeName(status.code()) + ")";
  if (status.code() == StatusCode::kUnavailable) {
    message += "; is handclaspd running at " + global.server +
               "? (--server HOST:PORT or $HANDCLASP_SERVER)";
  } else if (status.code() == StatusCode::kDeadlineExceeded) {
    message += "; no answer from " + global.server + " within --timeout " +
               std::to_string(global.timeout_s) + " s";
  }
  PrintError(message);
  return ExitCodeFor(status.code());
}

}  // namespace handclasp::cli
