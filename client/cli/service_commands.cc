// The server form of `solve` and the registration of every service command
// (service_commands.h lists their files). The error report they share is
// service_status.cc.
#include "client/cli/service_commands.h"

#include <cctype>
#include <string>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/service_json.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/cli/spool.h"
#include "client/lib/client.h"

namespace handclasp::cli {

// ---------------------------------------------------------------------------
// solve --cell --session

int RunServiceSolve(const ServiceSolveArgs& args, const GlobalOptions& global) {
  if (args.cell.empty() || args.session.empty()) {
    PrintError("a server solve needs both --cell ID and --session SID");
    return kExitInvalidArgument;
  }
  v1::SolveSessionRequest request;
  request.set_name(SessionName(args.cell, args.session));
  request.set_validate_only(args.validate_only);
  request.set_label(args.label);
  request.set_request_id(args.request_id);
  v1::Estimator estimator;
  std::string upper;
  for (char c : args.method)
    upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (!v1::Estimator_Parse(upper, &estimator) || estimator == v1::ESTIMATOR_UNSPECIFIED) {
    PrintError("--method " + args.method + ": expected optimal, paper, robust or auto");
    return kExitInvalidArgument;
  }
  request.mutable_options()->set_estimator(estimator);
  if (args.tilt_deg) request.mutable_options()->set_tilt_deg_override(*args.tilt_deg);
  if (args.sigma_mm) request.mutable_options()->set_prior_sigma_mm(*args.sigma_mm);
  if (args.tilt_sigma_deg) request.mutable_options()->set_tilt_sigma_deg(*args.tilt_sigma_deg);
  for (int k = 0; k < 2; ++k) {
    if (!args.estimate_tools[k]) continue;
    v1::ToolEstimation* tool = k == 0 ? request.mutable_options()->mutable_robot1_tool()
                                      : request.mutable_options()->mutable_robot2_tool();
    tool->set_estimate(true);
    if (args.tool_sigma_mm) tool->set_prior_sigma_mm(*args.tool_sigma_mm);
  }
  client::Client client(Connection(global));
  auto calibration = client.SolveSession(request);
  if (!calibration.ok()) {
    return ReportServiceError("solve " + request.name(), calibration.status(), global);
  }
  return Emit(global, CalibrationToJson(*calibration),
              "handclasp solve: " + request.name() + "\n\n" + FormatCalibrationTable(*calibration));
}

void AddServiceCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  AddCellCommands(app, global, exit_code);
  AddSessionCommands(app, global, exit_code);
  AddPointCommands(app, global, exit_code);
  AddCalibrationCommands(app, global, exit_code);
  AddWatchCommand(app, global, exit_code);
  AddAuditCommand(app, global, exit_code);
  AddSpoolCommands(app, global, exit_code);
}

}  // namespace handclasp::cli
