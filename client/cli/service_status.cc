#include "client/cli/service_status.h"

#include <string>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "core/text_terms.h"

namespace handclasp::cli {

int ReportServiceError(const std::string& what, const Status& status, const GlobalOptions& global) {
  std::string message =
      what + ": " + InCliTerms(status.message()) + " (" + StatusCodeName(status.code()) + ")";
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

std::string InCliTerms(const std::string& text) {
  // Longest first, so that "options.estimator OPTIMAL" wins over "options.estimator".
  static constexpr TermPair kFields[] = {
      {"options.robot1_tool.prior_sigma_mm", "--tool-sigma-mm"},
      {"options.robot2_tool.prior_sigma_mm", "--tool-sigma-mm"},
      {"options.robot1_tool.estimate", "--estimate-tools 1"},
      {"options.robot2_tool.estimate", "--estimate-tools 2"},
      {"options.estimator OPTIMAL", "--method optimal"},
      {"options.tilt_deg_override", "--tilt-deg"},
      {"options.tilt_sigma_deg", "--tilt-sigma-deg"},
      {"options.prior_sigma_mm", "--sigma-mm"},
      {"options.estimator", "--method"},
  };
  if (text.find("options.") == std::string::npos) return text;
  return ReplaceTerms(text, kFields);
}

}  // namespace handclasp::cli
