// `handclasp solve`: estimate b1_T_b2 from handclasp points.
//
//   offline  handclasp solve --points FILE.csv --mount MODEL
//                            [--method optimal|paper] [--tilt-deg X]
//   server   handclasp solve --cell ID --session SID ...   (not yet built)
//
// The table and JSON renderings of an offline result are exposed for tests
// and for the server form, which prints the same shapes.
#pragma once

#include <string>

#include "client/io/points_csv.h"
#include "core/estimator.h"

namespace handclasp::cli {

// Human-readable result: model, estimator, translation (mm), ZYZ Euler (deg),
// quaternion, RMS/max residual and an aligned per-point residual table.
// `points` gives the file lines of the rows (may be null: lines then shown
// as "-").
std::string FormatSolutionTable(const handclasp::Solution& solution,
                                const io::PointsFile* points);

}  // namespace handclasp::cli
