// Built without the gRPC service (HANDCLASP_BUILD_SERVICE=OFF): no bundles
// (their calibrations come from handclaspd, and replay reads the proto JSON).
#include "client/cli/bundle_commands.h"
#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"

namespace handclasp::cli {

void AddBundleCommand(CLI::App&, GlobalOptions&, int&) {}

int RunBundleReplay(const std::string&, const GlobalOptions&) {
  PrintError("solve --bundle needs a handclasp built with the service (HANDCLASP_BUILD_SERVICE)");
  return kExitOther;
}

}  // namespace handclasp::cli
