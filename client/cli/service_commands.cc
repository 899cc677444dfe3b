// The gRPC status -> exit status mapping and error report shared by the
// service commands (service_status.h), the server form of `solve`, and the
// registration of every service command (service_commands.h lists their
// files).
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

int ExitCodeForGrpc(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return kExitOk;
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
      return kExitInvalidArgument;
    case grpc::StatusCode::FAILED_PRECONDITION:
      return kExitFailedPrecondition;
    case grpc::StatusCode::NOT_FOUND:
      return kExitNotFound;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return kExitUnavailable;
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
      return kExitPermissionDenied;
    default:
      return kExitOther;
  }
}

int ReportGrpcError(const std::string& what, const grpc::Status& status,
                    const GlobalOptions& global) {
  std::string message = what + ": " + status.error_message() + " (" +
                        client::StatusCodeName(status.error_code()) + ")";
  if (status.error_code() == grpc::StatusCode::UNAVAILABLE) {
    message += "; is handclaspd running at " + global.server +
               "? (--server HOST:PORT or $HANDCLASP_SERVER)";
  } else if (status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
    message += "; no answer from " + global.server + " within --timeout " +
               std::to_string(global.timeout_s) + " s";
  }
  PrintError(message);
  return ExitCodeForGrpc(status.error_code());
}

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
  client::Client client(Connection(global));
  auto calibration = client.SolveSession(request);
  if (!calibration.ok()) {
    return ReportGrpcError("solve " + request.name(), calibration.status(), global);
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
