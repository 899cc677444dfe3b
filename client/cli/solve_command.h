// `handclasp solve`: estimate b1_T_b2 from handclasp points.
//
//   offline  handclasp solve --points FILE.csv --mount MODEL
//                            [--method auto|optimal|robust|paper]
//                            [--tilt-deg X] [--sigma-mm S] [--tilt-sigma-deg S]
//   server   handclasp solve --cell ID --session SID ...
//
// The table and JSON renderings of an offline result are exposed for tests
// and for the server form, which prints the same shapes.
#pragma once

#include <string>

#include "client/cli/solution_json.h"
#include "client/io/points_csv.h"
#include "core/estimator.h"

namespace handclasp::cli {

// Human-readable result: model, estimator, translation (mm), ZYZ Euler (deg),
// quaternion, RMS/max residual, the 95% intervals, diagnostics and the
// installation check, an aligned per-point residual table (outliers marked)
// and the warnings as "warning: ..." lines. `points` gives the file lines of
// the rows (may be null: lines then shown as "-"); `request` what was asked
// for (may be null).
std::string FormatSolutionTable(const handclasp::Solution& solution, const io::PointsFile* points,
                                const SolveRequestInfo* request = nullptr);

}  // namespace handclasp::cli
