// The base frame together with the robots' tool-centre-point offsets
// (core/README.md, "Tool offsets estimated with the base frame").
//
// A handclasp that carries both flange poses (f_k, R_k) gives, with the tool
// offsets t1, t2 in their flange frames,
//
//   f1_i + R1_i t1 = b1_R_b2 (f2_i + R2_i t2) + b1_t_b2,
//
// with b1_R_b2 in the installation's family. Either offset is fixed at its
// nominal value, estimated freely, or estimated with a prior (nominal value
// and a per-axis standard deviation). For a fixed rotation the rest (the
// translation and the offsets) is a linear least-squares problem, solved
// exactly; the rotation is found by a global search over the family's angles
// of that profile (core/tool_fit/profile.h). An offset component that the
// flange orientations cannot determine (all of them share an axis, or are all
// the same) is kept at its nominal value and reported.
//
// Usage:
//   handclasp::ToolProblem problem;
//   problem.poses = ...;                       // one FlangePoses per handclasp
//   problem.tools[0] = {nominal1_mm, true};    // estimate robot 1's offset
//   problem.model = *handclasp::ParseModel("floor:floor");
//   auto solution = handclasp::SolveWithTools(problem, handclasp::EstimatorKind::kAuto);
//   // solution->tools[0].offset_mm, .ci95_mm, solution->warnings
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/conventions.h"
#include "core/estimator.h"
#include "core/model.h"
#include "core/point_pair.h"
#include "core/status.h"
#include "core/stop_poller.h"

namespace handclasp {

// Both flange poses of one handclasp, each in its own robot's base frame.
struct FlangePoses {
  Pose b1_flange;  // robot 1's flange in b1
  Pose b2_flange;  // robot 2's flange in b2
};
using FlangePoseList = std::vector<FlangePoses>;

// What is known of one robot's tool offset (flange frame, mm).
struct ToolOption {
  Eigen::Vector3d nominal_mm = Eigen::Vector3d::Zero();
  bool estimate = false;
  // With `estimate`: the nominal value is a prior of this standard deviation
  // per axis (tol::kMinToolSigma_mm .. tol::kMaxSigma_mm); unset: free.
  std::optional<double> prior_sigma_mm;
};

struct ToolProblem {
  FlangePoseList poses;
  std::array<ToolOption, 2> tools;  // tools[0] is robot 1's
  Model model;
  // sigma_mm as for the base-only problem; tilt_sigma_deg is not supported
  // with estimated offsets (refused).
  SolveOptions options;
  StopCheck stop;
};

// The joint problem of stored handclasps: their tool-tip points and, where
// known, the flange poses they were computed from (flange[k][i], robot k+1).
// An estimated robot needs its pose on every handclasp, and its nominal offset
// is the one the tips were computed with, R^T (tip - f), which must be the
// same (to 1e-6 mm) on every handclasp; a robot taken as exact keeps its tips
// (identity "flange", no offset). Errors are FAILED_PRECONDITION with row()
// the handclasp and field() "robot1_pose" / "robot2_pose" (missing) or
// "tool1" / "tool2" (another offset than the first handclasp's). The options,
// model and priors are the caller's to set.
StatusOr<ToolProblem> ToolProblemFromTips(
    const PointPairs& tips, const std::array<std::vector<std::optional<Pose>>, 2>& flange,
    const std::array<bool, 2>& estimate);

// The tool-tip points of the poses with these offsets: f_k + R_k t_k.
PointPairs TipPoints(const FlangePoseList& poses, const Eigen::Vector3d& tool1_mm,
                     const Eigen::Vector3d& tool2_mm);

// Validates the problem (poses finite and in range, rotations proper, options,
// enough points for the unknowns) and solves it. With no offset estimated it
// is exactly Solve() on the nominal tip points. kPaper is refused with an
// offset estimated; kAuto is robust when n >= minimum + tol::kRobustExtraPoints.
// Solution::tools has one entry per estimated offset; residuals, uncertainty
// (marginal over the offsets) and diagnostics are those of the joint model.
StatusOr<Solution> SolveWithTools(const ToolProblem& problem, EstimatorKind kind);

// For `advise`: how to orient the wrists at the next handclasps so that the
// estimated offsets become well determined, one sentence per estimated
// offset (which flange axis to turn about and why, or that it is fine).
std::vector<std::string> AdviseToolOrientations(const std::vector<ToolEstimate>& tools);

// Fewest handclasps for the joint problem: the base-only minimum, and enough
// equations for the unknowns plus one degree of freedom.
int MinimumToolPoints(const RotationFamily& family, int estimated_tools);

}  // namespace handclasp
