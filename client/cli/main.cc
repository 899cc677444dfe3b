// `handclasp`: the command-line client of the handclasp calibration service.
//
// Every subcommand lives in its own file and registers itself through an
// Add*Command function (commands.h); global flags (global_options.h) are
// accepted before or after the subcommand. Exit statuses: exit_codes.h.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <iostream>
#include <string>

#include "client/cli/bundle_commands.h"
#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/field_commands.h"
#include "client/cli/global_options.h"
#include "client/cli/report_command.h"
#include "client/cli/service_commands.h"

// The function-try-block: an exception outside parsing (std::bad_alloc while the commands
// are set up) is reported like any other internal error, not by std::terminate.
int main(int argc, char** argv) try {
  using namespace handclasp::cli;  // NOLINT(build/namespaces)

  CLI::App app{
      "handclasp: calibrate the relative base frames of two cooperating "
      "robots from handclasp points",
      "handclasp"};
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return "handclasp: error: " + std::string(e.what()) +
           "\nRun with --help for more information.\n";
  });
  app.require_subcommand(1);

  GlobalOptions global;
  int exit_code = kExitOk;
  AddGlobalOptions(app, global);
  AddSolveCommand(app, global, exit_code);
  AddAdviseCommand(app, global, exit_code);
  AddServiceCommands(app, global, exit_code);
  AddFieldCommands(app, global, exit_code);
  AddReportCommand(app, global, exit_code);
  AddBundleCommand(app, global, exit_code);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version are "errors" with exit status 0.
    return app.exit(e) == 0 ? kExitOk : kExitInvalidArgument;
  } catch (const std::exception& e) {
    PrintError(std::string("internal error: ") + e.what());
    return kExitOther;
  }
  return exit_code;
} catch (const std::exception& e) {
  std::fprintf(stderr, "handclasp: internal error: %s\n", e.what());
  return 1;
}
