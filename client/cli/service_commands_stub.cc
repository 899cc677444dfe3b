// Built without the gRPC service (HANDCLASP_BUILD_SERVICE=OFF): no service
// commands; a server solve explains why it cannot run.
#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/service_commands.h"

namespace handclasp::cli {

int RunServiceSolve(const ServiceSolveArgs&, const GlobalOptions&) {
  PrintError(
      "this handclasp was built without the service client (HANDCLASP_BUILD_SERVICE=OFF); "
      "solve offline with --points FILE --mount MODEL");
  return kExitOther;
}

void AddServiceCommands(CLI::App&, GlobalOptions&, int&) {}

}  // namespace handclasp::cli
