// The field-workflow commands of `handclasp` (they talk to handclaspd):
//
//   export --cell ID (--version N | --active) --convention abb|kuka|fanuc|yaskawa|zyz
//       robot 2's base frame in robot 1's, as a controller's base-frame
//       screen takes it (export_command.cc)
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "client/cli/global_options.h"

namespace handclasp::cli {

// Registers the field-workflow commands (call after AddServiceCommands).
void AddFieldCommands(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddExportCommand(CLI::App& app, GlobalOptions& global, int& exit_code);

}  // namespace handclasp::cli
