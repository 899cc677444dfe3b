// `paper`: Gan, Dai, Dong (2014), reproduced for comparison and traceability.
//
//  1. Preliminary matrix from the linear 12-unknown fit p1 = M p2 + t (exactly
//     4 points in the paper; least squares over all points when there are more).
//  2. Orthonormalisation onto the family in the Frobenius norm (eqs. 2-3):
//     eq. 10-11 for floor/floor, eq. 29-30 for floor/ceiling (with the
//     misprint fixed: the (2,2) entry is -alpha, as in eq. 25, which makes the
//     result a proper rotation), eq. 21 for the tilt family by
//     Levenberg-Marquardt (Ceres, started from the global maximiser so that it
//     cannot stop in the wrong local minimum), SVD for SO(3).
//  3. t = mean(p1_i - R p2_i) (eq. 12, with its "bj" read as b2).
#include <Eigen/QR>
#include <memory>

#include "core/estimator.h"
#include "core/estimators/estimators.h"
#include "core/estimators/family_cost.h"
#include "core/family_fit.h"
#include "core/validation.h"

namespace handclasp::internal {
namespace {

// Least-squares M of p1 - c1 = M (p2 - c2); centring first is the same fit
// as the 12-unknown system with the translation and is better conditioned.
Eigen::Matrix3d LinearFit(const PointPairs& points) {
  const int n = static_cast<int>(points.size());
  Eigen::MatrixX3d a(n, 3), b(n, 3);
  for (int i = 0; i < n; ++i) {
    a.row(i) = points[i].b1_p_mm.transpose();
    b.row(i) = points[i].b2_p_mm.transpose();
  }
  a.rowwise() -= a.colwise().mean();
  b.rowwise() -= b.colwise().mean();
  // a_i^T = b_i^T M^T  ->  M^T = argmin |B X - A|.
  const Eigen::Matrix3d m_t = b.colPivHouseholderQr().solve(a);
  return m_t.transpose();
}

void PolishFrobenius(const RotationFamily& family, const Eigen::Matrix3d& m, FamilyFit& fit,
                     SolverSummary& summary) {
  double a[2] = {fit.angles_rad[0], fit.angles_rad[1]};
  ceres::Problem problem;
  problem.AddResidualBlock(FrobeniusResidual<2>::Create(family, m), nullptr, a);
  ceres::Solver::Summary s;
  ceres::Solve(PolishOptions(), &problem, &s);
  RecordSummary(s, summary);
  if (s.IsSolutionUsable() && s.final_cost <= s.initial_cost) {
    fit.angles_rad = Eigen::Vector3d(a[0], a[1], 0);
    fit.rotation = family.Rotation(a);
  }
}

class PaperEstimator final : public Estimator {
 public:
  EstimatorKind kind() const override { return EstimatorKind::kPaper; }

  Status Validate(const Problem& problem) const override {
    if (Status s = ValidateForLinearFit(problem.points); !s.ok()) return s;
    return ValidateForFamily(problem.points, problem.model.family);
  }

  StatusOr<Solution> Solve(const Problem& problem) const override {
    if (Status s = Validate(problem); !s.ok()) return s;
    StopPoller stop(problem.stop);
    return SolvePaper(problem, stop);
  }
};

}  // namespace

StatusOr<Solution> SolvePaper(const ProblemView& problem, StopPoller& stop) {
  if (Status s = stop.Poll(); !s.ok()) return s;
  const RotationFamily& family = problem.model.family;
  const Eigen::Matrix3d b1_M_b2 = LinearFit(problem.points);
  if (Status s = stop.Poll(); !s.ok()) return s;
  if (!b1_M_b2.allFinite()) {
    return FailedPrecondition(ErrorKind::kDegenerateGeometry,
                              "the paper's linear fit is singular for these points; "
                              "use --method optimal");
  }
  FamilyFit fit = BestRotationInFamily(family, b1_M_b2);
  if (!fit.determined) {
    return FailedPrecondition(ErrorKind::kDegenerateGeometry,
                              "the paper's preliminary matrix has no unique nearest " +
                                  family.Describe() + " rotation; use --method optimal");
  }
  Solution solution;
  solution.model = problem.model;
  solution.estimator = EstimatorKind::kPaper;
  solution.free_parameters = family.free_parameters();
  switch (family.kind) {
    case FamilyKind::kAboutZ:
      solution.summary.method = family.tilt_rad == 0.0
                                    ? "linear fit + closed form eq. 10-11 + mean eq. 12"
                                    : "linear fit + closed form eq. 29-30 + mean eq. 12";
      solution.summary.report = "closed form";
      break;
    case FamilyKind::kKnownTilt:
      solution.summary.method = "linear fit + eq. 21 by Levenberg-Marquardt + mean eq. 12";
      PolishFrobenius(family, b1_M_b2, fit, solution.summary);
      break;
    case FamilyKind::kFree:
      solution.summary.method = "linear fit + SVD projection onto SO(3) + mean eq. 12";
      solution.summary.report = "closed form";
      break;
  }
  solution.b1_R_b2 = fit.rotation;
  Eigen::Vector3d t_mm = Eigen::Vector3d::Zero();
  for (const auto& p : problem.points) t_mm += p.b1_p_mm - fit.rotation * p.b2_p_mm;
  solution.b1_t_b2_mm = t_mm / static_cast<double>(problem.points.size());
  ComputeResiduals(problem.points, solution);
  if (Status s = stop.Poll(); !s.ok()) return s;
  return solution;
}

std::unique_ptr<Estimator> MakePaperEstimator() { return std::make_unique<PaperEstimator>(); }

}  // namespace handclasp::internal
