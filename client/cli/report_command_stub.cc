// Built without the gRPC service: no `report` (it reads from handclaspd).
#include "client/cli/report_command.h"

namespace handclasp::cli {

void AddReportCommand(CLI::App&, GlobalOptions&, int&) {}

}  // namespace handclasp::cli
