// Simulated handclasps with flange poses and wrong tool offsets, for the
// joint base-and-tool fit (core/tool_fit.h): its statistical tests and
// tool_fit_bench.
//
// Per handclasp: a tool-tip position P in robot 1's frame (the random box
// layout of simulation.h), the same position in robot 2's frame through the
// truth, a flange orientation for each robot (a base orientation turned by
// `spread` deg about a random axis, so that the orientations lie `spread` from
// their centre and about 1.4 x spread from each other; for the degenerate
// sets about the flange z axis only, or not at all), the flange position that
// puts the TRUE tool tip at P, plus Gaussian noise per coordinate. The
// nominal tool offsets the solver is given are the true ones moved by
// tcp_error_mm in a random direction. Rotations are built with
// Eigen::AngleAxisd, independently of core.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <random>

#include "core/tool_fit.h"
#include "tests/sim/simulation.h"

namespace handclasp::sim {

enum class OrientationSet {
  kSpread,      // random axes, angle spread_deg
  kSharedAxis,  // robot 1 turns about its flange z axis only (robot 2 spread)
  kIdentical,   // robot 1 keeps one orientation (robot 2 spread)
};

struct ToolScenario {
  Family family = Family::kFloorFloor;
  int points = 12;
  double noise_mm = 0.3;      // per coordinate of each flange position
  double tcp_error_mm = 2.0;  // |nominal - true| of each tool
  double spread_deg = 30.0;   // orientation spread
  OrientationSet orientations = OrientationSet::kSpread;
  Eigen::Vector3d tool1_mm{10.0, -5.0, 180.0};  // true offsets, flange frame
  Eigen::Vector3d tool2_mm{-8.0, 12.0, 220.0};
};

struct ToolTrial {
  Pose truth;
  handclasp::Model model;
  std::array<Eigen::Vector3d, 2> true_tool_mm, nominal_tool_mm;
  handclasp::FlangePoseList poses;
};

ToolTrial MakeToolTrial(const ToolScenario& scenario, std::mt19937_64& rng);

// The Cramer-Rao bound of the translation (trace of its covariance, mm^2) for
// the joint model with the given offsets estimated, at the truth, for
// per-coordinate flange noise sigma_mm on both robots. Computed here from the
// model's Jacobian, independently of core/tool_fit's own.
double TranslationCrb_mm2(const ToolTrial& trial, bool estimate1, bool estimate2, double sigma_mm);

// Errors of a solution against the truth.
double TranslationError_mm(const ToolTrial& trial, const handclasp::Solution& solution);
// |estimated - true| of robot k's tool (0-based k), nominal when not estimated.
double ToolError_mm(const ToolTrial& trial, const handclasp::Solution& solution, int k);

}  // namespace handclasp::sim
