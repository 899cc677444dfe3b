// `handclasp advise`: where to put the next handclasps.
//
//   handclasp advise --points FILE.csv --mount MODEL
//                    [--workspace xmin,xmax,ymin,ymax,zmin,zmax] [--count K]
//                    [--method auto|optimal|robust|paper] [--tilt-deg X]
//                    [--sigma-mm S] [--tilt-sigma-deg S]
//
// Solves the points exactly as `handclasp solve --points` does, then asks
// the core (core/advice.h) for the K positions that shrink the predicted 95%
// intervals the most, and prints them in robot 1's frame (and, to help jog
// robot 2, in robot 2's frame through the current estimate) with the current
// and the predicted intervals.
//
// JSON keys: model, estimator, method_requested, input, count,
//   workspace {min_mm [3], max_mm [3], default (bool)},
//   suggestions [{b1_p_mm [3], b2_p_mm [3]}],
//   current and predicted {translation_ci95_mm [3] | null,
//                          rotation_ci95_deg | null},
//   warnings [strings] (of the solve).
#pragma once

#include <optional>
#include <string>

#include "core/advice.h"
#include "core/status.h"

namespace handclasp::cli {

// Parses "xmin,xmax,ymin,ymax,zmin,zmax" (mm). Errors are kInvalidArgument
// with a message that names the problem (count, a non-number, min > max).
StatusOr<Workspace> ParseWorkspace(const std::string& text);

}  // namespace handclasp::cli
