// Built without the gRPC service (HANDCLASP_BUILD_SERVICE=OFF): no
// field-workflow commands (they all talk to handclaspd).
#include <CLI/CLI.hpp>

#include "client/cli/global_options.h"

namespace handclasp::cli {

// field_commands.h is not included: it needs the generated proto headers.
void AddFieldCommands(CLI::App&, GlobalOptions&, int&);
void AddFieldCommands(CLI::App&, GlobalOptions&, int&) {}

}  // namespace handclasp::cli
