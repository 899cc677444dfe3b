// Built without the gRPC service (HANDCLASP_BUILD_SERVICE=OFF): no
// field-workflow commands (they all talk to handclaspd).
#include "client/cli/field_commands.h"

namespace handclasp::cli {

void AddFieldCommands(CLI::App&, GlobalOptions&, int&) {}

}  // namespace handclasp::cli
