#include "client/cli/field_commands.h"

namespace handclasp::cli {

void AddFieldCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  AddExportCommand(app, global, exit_code);
}

}  // namespace handclasp::cli
