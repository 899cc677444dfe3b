// `handclasp report --cell ID -o FILE.html`: the cell's calibration history,
// the latest version's residuals and 95% bounds, and its point layout as one
// self-contained HTML file (report_html.h renders it; this command fetches
// the data from handclaspd: the cell, every version, the activation log
// replayed from the watch stream, and the latest version's points).
//
// This header needs no generated proto code; without the service
// (HANDCLASP_BUILD_SERVICE=OFF) AddReportCommand adds nothing.
#pragma once

#include <CLI/CLI.hpp>

#include "client/cli/global_options.h"

namespace handclasp::cli {

void AddReportCommand(CLI::App& app, GlobalOptions& global, int& exit_code);

}  // namespace handclasp::cli
