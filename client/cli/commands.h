// Registration of the subcommands of `handclasp`. Each command lives in its
// own file and adds itself to the app with a function of this shape:
//
//   void AddFooCommand(CLI::App& app, GlobalOptions& global, int& exit_code);
//
// It creates the subcommand (with fallthrough, for the global flags), binds
// its flags to state it owns and sets a callback that runs the command after
// the whole command line was parsed, writes stdout/stderr and stores the exit
// status (exit_codes.h) in `exit_code`. main.cc calls every Add*Command.
#pragma once

#include <CLI/CLI.hpp>

#include "client/cli/global_options.h"

namespace handclasp::cli {

// Creates a subcommand configured the way every command needs it.
inline CLI::App* NewCommand(CLI::App& app, const std::string& name,
                            const std::string& description) {
  CLI::App* command = app.add_subcommand(name, description);
  command->fallthrough();  // global flags after the subcommand name
  return command;
}

// Prints "handclasp: error: <message>" to stderr.
void PrintError(const std::string& message);

// Offline (--points) and server (--cell/--session) solve.
void AddSolveCommand(CLI::App& app, GlobalOptions& global, int& exit_code);

// Offline next-point advice (--points): advise_command.h.
void AddAdviseCommand(CLI::App& app, GlobalOptions& global, int& exit_code);

}  // namespace handclasp::cli
