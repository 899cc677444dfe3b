// The estimators of b1_T_b2 = (b1_R_b2, b1_t_b2) from handclasp points, behind
// one interface and one result type.
//
//   paper    Gan, Dai, Dong (2014): linear 12-unknown least-squares fit
//            p1 = M p2 + t, M projected onto the family in the Frobenius norm
//            (eqs. 2-3; closed forms eqs. 10-11 and 29-30; eq. 21 by
//            Levenberg-Marquardt), then t = mean(p1_i - R p2_i) (eq. 12).
//   optimal  argmin over the family of sum_i |p1_i - R p2_i - t|^2, the
//            maximum-likelihood answer for isotropic Gaussian tool-tip errors.
//            Global: closed form for 1-DOF families and SO(3); for the 2-DOF
//            family a closed form in phi inside a global 1-D search over psi,
//            refined with Ceres.
//   robust   `optimal` under a hard-redescending (skipped) loss: a
//            least-median start from every minimal subset (or 2000 seeded
//            random ones), a scale from the median residual, points beyond
//            the chi(3) 99.5% quantile of that scale treated as outliers, and
//            the maximum-likelihood fit on the rest, iterated to a fixed point.
//   auto     robust when the points leave enough redundancy to tell an outlier
//            from the rest (n >= MinimumPoints + 4), optimal otherwise.
//
// Every solution also carries its uncertainty (core/uncertainty.h) and
// diagnostics (core/diagnostics.h).
//
// Usage:
//   handclasp::Problem problem{points, *handclasp::ParseModel("floor:wall")};
//   auto solution = handclasp::Solve(problem, handclasp::EstimatorKind::kOptimal);
//   if (!solution.ok()) report(solution.status());
#pragma once

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/diagnostics.h"
#include "core/model.h"
#include "core/point_pair.h"
#include "core/status.h"
#include "core/stop_poller.h"
#include "core/tool_estimate.h"
#include "core/uncertainty.h"

namespace handclasp {

enum class EstimatorKind { kPaper, kOptimal, kRobust, kAuto };

StatusOr<EstimatorKind> ParseEstimatorKind(std::string_view name);
std::string_view EstimatorName(EstimatorKind kind);

struct SolveOptions {
  // A-priori per-coordinate tool-tip error of each robot, mm. When given, the
  // intervals use it (normal quantiles) instead of the residual scale; needed
  // when 3n - k is near zero.
  std::optional<double> sigma_mm;
  // Treat the installation tilt as a soft prior of this standard deviation
  // (deg, tol::kMinTiltSigma_deg..90) instead of a hard constraint: the fit is
  // over SO(3) with the relative tilt pulled towards the model's. Ignored for
  // the free family.
  std::optional<double> tilt_sigma_deg;
};

// Checks the options (finite, positive) before anything is solved.
Status ValidateOptions(const SolveOptions& options);

// StopCheck (core/stop_poller.h) lets the caller stop a solve that is no
// longer wanted (its deadline passed, the RPC was cancelled, the server shuts
// down). The core polls it between the steps of a solve and every
// StopPoller::kItemsPerPoll items of work inside them (the minimal-subset
// search, the refits, the 1-D searches, every Ceres iteration, uncertainty and
// diagnostics), so that a solve of 100,000 points stops within milliseconds of
// the answer turning non-OK, and returns that status (CANCELLED or
// DEADLINE_EXCEEDED) unchanged instead of a solution. Empty: never stops.

struct Problem {
  Problem() = default;
  Problem(PointPairs points_in, Model model_in, SolveOptions options_in = {})
      : points(std::move(points_in)), model(std::move(model_in)), options(options_in) {}

  PointPairs points;
  Model model;
  SolveOptions options;
  StopCheck stop;  // not part of the problem's content; see StopCheck
};

struct SolverSummary {
  // "closed form" or the chain of methods used, e.g.
  // "global 1-D search over psi + Ceres Levenberg-Marquardt".
  std::string method;
  int iterations = 0;  // Ceres iterations (0 for closed forms)
  bool converged = true;
  double initial_cost = 0;  // Ceres cost (0.5 * RSS in mm^2) before refinement
  double final_cost = 0;    // and after
  std::string report;       // one line, human readable
};

// What the robust estimator decided, and why.
struct RobustInfo {
  double scale_mm = 0;      // per-coordinate residual scale from the median
  double threshold_mm = 0;  // residual norms above this are outliers
  int iterations = 0;
  // What chance alone leaves out: on clean data a point lies beyond the
  // threshold with probability 1 - tol::kOutlierQuantile (0.5%), so of n good
  // points about 0.005 n are left out, and at most chance_upper_bound in
  // tol::kChanceOutlierLevel (99%) of sets (the binomial quantile).
  double expected_by_chance = 0;
  int chance_upper_bound = 0;
  // The outliers with the largest residuals, largest first (at most
  // tol::kOutlierExamples); Solution::outliers has them all.
  std::vector<int> worst_outliers;
};

struct Solution {
  Eigen::Matrix3d b1_R_b2 = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b1_t_b2_mm = Eigen::Vector3d::Zero();
  // |p1_i - R p2_i - t| per input point, in input order.
  std::vector<double> residuals_mm;
  double rss_mm2 = 0;  // sum of squared residual norms
  double rms_mm = 0;   // sqrt(rss / n)
  double max_residual_mm = 0;
  int free_parameters = 0;  // rotation angles + 3
  int points_used = 0;
  Model model;
  EstimatorKind estimator = EstimatorKind::kOptimal;  // the one that ran (never kAuto)
  SolverSummary summary;
  // Input indices the fit left out (robust), ascending; empty otherwise.
  std::vector<int> outliers;
  std::optional<RobustInfo> robust;
  // True when a tilt prior replaced the hard constraint (tilt_sigma_deg).
  bool tilt_prior = false;
  Uncertainty uncertainty;
  Diagnostics diagnostics;
  // One entry per tool offset estimated with the base frame (core/tool_fit.h),
  // robot 1's first; empty for the base-only problem.
  std::vector<ToolEstimate> tools;
  // Plain-words warnings: outliers, installation, geometry, redundancy.
  std::vector<std::string> warnings;
};

class Estimator {
 public:
  virtual ~Estimator() = default;
  virtual EstimatorKind kind() const = 0;
  // Checks everything Solve() relies on; Solve() calls it first, so a problem
  // that passes is solved without any further precondition.
  virtual Status Validate(const Problem& problem) const = 0;
  virtual StatusOr<Solution> Solve(const Problem& problem) const = 0;
};

std::unique_ptr<Estimator> MakeEstimator(EstimatorKind kind);

// The estimator `auto` resolves to for this problem.
EstimatorKind ResolveEstimator(const Problem& problem, EstimatorKind kind);

// The whole pipeline: options checked, estimator resolved and run, then
// uncertainty, diagnostics and warnings filled in.
StatusOr<Solution> Solve(const Problem& problem, EstimatorKind kind);

// Fills residuals_mm, rss_mm2, rms_mm, max_residual_mm and points_used from
// the points and the transform already in `solution`.
void ComputeResiduals(const PointPairs& points, Solution& solution);

}  // namespace handclasp
