// The `handclasp` commands that talk to handclaspd:
//
//   cell create --cell ID --mount1 M --mount2 M [--model1 NAME] [--model2 NAME]
//   cell get --cell ID | cell list                              (cell_commands.cc)
//   session open --cell ID | session list --cell ID
//   session get|close --cell ID --session SID                   (session_commands.cc)
//   (session open|close, point exclude, activate and reject take --request-id R too:
//   repeating a command with the same id writes nothing new and prints the first result)
//   point add --cell ID --session SID --p1 X,Y,Z --p2 X,Y,Z [--request-id R]
//   point import --cell ID --session SID FILE.csv     (idempotent per file content)
//   point list --cell ID --session SID
//   point exclude --point cells/C/sessions/S/points/P --reason TEXT
//                 (or --cell C --session S --point P)         (point_commands.cc)
//   solve --cell ID --session SID [--method M] [--validate-only] [--request-id R]
//                 (solve_command.cc; RunServiceSolve in service_commands.cc)
//   history --cell ID [--since T] [--until T] [--state S]
//   show --cell ID (--version N | --active [--at T])
//   activate|reject --cell ID --version N --reason TEXT
//   compare --cell ID --from N --to M [--radius-mm R]          (calibration_commands.cc)
//   watch --cell ID [--count N] [--after-sequence S]           (watch_command.cc)
//   audit --cell ID [--limit N] [--action A]                   (audit_command.cc)
//   spool list | spool flush                                   (spool_commands.cc)
//
// With --spool DIR (or $HANDCLASP_SPOOL), a point add / point import the
// server cannot take now (UNAVAILABLE, DEADLINE_EXCEEDED) is spooled and
// exits 0; every command that talks to the server first sends the spool
// (spool.h).
// IDs may also be given as full resource names (cells/c1, cells/c1/sessions/3).
// Times T are RFC 3339 (2024-05-01T12:00:00Z, 2024-05-01T14:00:00+02:00).
// Exit statuses: ExitCodeFor (exit_codes.h), reported by ReportServiceError (service_status.h).
// Built without the service (HANDCLASP_BUILD_SERVICE=OFF), these commands
// are absent and a server solve says so (service_commands_stub.cc).
#pragma once

#include <CLI/CLI.hpp>
#include <array>
#include <optional>
#include <string>

#include "client/cli/global_options.h"

namespace handclasp::cli {

// The server form of `solve`.
struct ServiceSolveArgs {
  std::string cell;
  std::string session;
  std::string method = "auto";           // optimal | paper | robust | auto (as offline)
  std::optional<double> tilt_deg;        // SolveOptions.tilt_deg_override
  std::optional<double> sigma_mm;        // SolveOptions.prior_sigma_mm
  std::optional<double> tilt_sigma_deg;  // SolveOptions.tilt_sigma_deg
  // SolveOptions.robot1_tool / robot2_tool: estimate, and the prior (mm).
  std::array<bool, 2> estimate_tools = {false, false};
  std::optional<double> tool_sigma_mm;
  bool validate_only = false;
  std::string label;
  std::string request_id;  // SolveSessionRequest.request_id; empty: random
};
int RunServiceSolve(const ServiceSolveArgs& args, const GlobalOptions& global);

// --request-id of the writes a script may repeat (session open|close, point
// add|exclude, the server solve, activate, reject): the exactly-once key the
// server dedups on; empty = a random one per run (the client library's).
inline CLI::Option* AddRequestIdOption(CLI::App* command, std::string* request_id) {
  return command->add_option(
      "--request-id", *request_id,
      "exactly-once key (at most 128 characters): repeating the command with the same id "
      "writes nothing new and prints the first result (default: random)");
}

// Registers cell, session, point, history, show, activate, reject, compare,
// watch, audit and spool (each of the others below).
void AddServiceCommands(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddCellCommands(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddSessionCommands(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddPointCommands(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddCalibrationCommands(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddWatchCommand(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddAuditCommand(CLI::App& app, GlobalOptions& global, int& exit_code);

}  // namespace handclasp::cli
