// Factories of the concrete estimators (private to core/; use MakeEstimator).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "core/stop_poller.h"

namespace handclasp::internal {

std::unique_ptr<Estimator> MakeOptimalEstimator();
std::unique_ptr<Estimator> MakePaperEstimator();
std::unique_ptr<Estimator> MakeRobustEstimator();

// What an estimator reads of a Problem, by reference: the robust refits and
// the installation check solve subsets of the points, or the same points
// under another model, without copying them (a copy of 100,000 points costs
// 15-40 ms in page faults on the development machine).
struct ProblemView {
  ProblemView(const Problem& p)  // NOLINT(google-explicit-constructor): a view of it
      : points(p.points), model(p.model), options(p.options) {}
  ProblemView(const PointPairs& points_in, const Model& model_in, const SolveOptions& options_in)
      : points(points_in), model(model_in), options(options_in) {}
  const PointPairs& points;
  const Model& model;
  const SolveOptions& options;
};

// The estimators' work on a problem that already passed that estimator's
// Validate(): Solve() validates once and every later step (the robust
// refits, the installation check) reuses it. Each polls `stop` between and
// inside its steps and returns a non-OK answer unchanged.
StatusOr<Solution> SolveOptimal(const ProblemView& problem, StopPoller& stop);
StatusOr<Solution> SolvePaper(const ProblemView& problem, StopPoller& stop);
StatusOr<Solution> SolveRobust(const ProblemView& problem, StopPoller& stop);
// The robust fit's bookkeeping, shared with the joint fit of core/tool_fit:
// RobustInfo's chance figures and worst outliers from solution.outliers and
// residuals_mm, and the outlier warnings in plain words.
void SummariseOutliers(const Solution& solution, RobustInfo& info);
void WarnAboutOutliers(const Solution& solution, std::vector<std::string>& warnings);

StatusOr<Solution> SolveValidated(EstimatorKind kind, const ProblemView& problem, StopPoller& stop);

}  // namespace handclasp::internal
