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
//
// Usage:
//   handclasp::Problem problem{points, *handclasp::ParseModel("floor:wall")};
//   auto solution = handclasp::Solve(problem, handclasp::EstimatorKind::kOptimal);
//   if (!solution.ok()) report(solution.status());
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/model.h"
#include "core/point_pair.h"
#include "core/status.h"

namespace handclasp {

enum class EstimatorKind { kPaper, kOptimal };

StatusOr<EstimatorKind> ParseEstimatorKind(std::string_view name);
std::string_view EstimatorName(EstimatorKind kind);

struct Problem {
  PointPairs points;
  Model model;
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
  EstimatorKind estimator = EstimatorKind::kOptimal;
  SolverSummary summary;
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

// Convenience: MakeEstimator(kind)->Solve(problem).
StatusOr<Solution> Solve(const Problem& problem, EstimatorKind kind);

// Fills residuals_mm, rss_mm2, rms_mm, max_residual_mm and points_used from
// the points and the transform already in `solution`.
void ComputeResiduals(const PointPairs& points, Solution& solution);

}  // namespace handclasp
