// Next-point advice: where to put the next K handclasps so that the predicted
// uncertainty of the calibration drops the most.
//
// Greedy optimal design on the linearised model of core/uncertainty.h: the
// information of a handclasp at robot-1 position p (robot-2 position
// R^T (p - t) from the current estimate) is J(p)^T J(p); each step adds the
// candidate of a grid over the workspace that minimises
//   trace(C_tt) + L^2 trace(C_ww),
// the mean squared displacement error of a point at distance L (half the
// workspace diagonal) from the translation's centre, so that translation and
// rotation are weighed in one unit (mm^2).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "core/estimator.h"
#include "core/status.h"
#include "core/uncertainty.h"

namespace handclasp {

// An axis-aligned box in robot 1's frame, mm.
struct Workspace {
  Eigen::Vector3d min_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d max_mm = Eigen::Vector3d::Zero();
};

// The bounding box of the points (robot 1's frame) grown by 50% about its
// centre; an axis thinner than 20% of the widest is widened to that, so that
// a flat layout still gets advice off its plane.
Workspace DefaultWorkspace(const PointPairs& points);

struct AdviceOptions {
  int count = 3;                       // K, 1..50
  std::optional<Workspace> workspace;  // default: DefaultWorkspace
  int grid_per_axis = 9;               // candidates: grid^3 points of the box
};

struct Advice {
  Workspace workspace;
  std::vector<Eigen::Vector3d> b1_p_mm;  // suggested positions, robot 1's frame
  std::vector<Eigen::Vector3d> b2_p_mm;  // the same through the current estimate
  Uncertainty current;                   // of the solution as it is
  Uncertainty predicted;                 // after adding the suggestions
};

// Precondition: `solution` solves `problem` (same points and model). Needs a
// residual scale (3n - k > 0) or problem.options.sigma_mm.
StatusOr<Advice> Advise(const Problem& problem, const Solution& solution,
                        const AdviceOptions& options);

}  // namespace handclasp
