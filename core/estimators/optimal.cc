// `optimal`: the global least-squares fit over the rotation family.
#include <memory>

#include "core/estimator.h"
#include "core/estimators/estimators.h"
#include "core/estimators/family_cost.h"
#include "core/family_fit.h"
#include "core/validation.h"

namespace handclasp::internal {
namespace {

// Centroids and the cross-covariance M = sum (p1_i - c1)(p2_i - c2)^T.
struct Moments {
  Eigen::Vector3d b1_c_mm, b2_c_mm;
  Eigen::Matrix3d m;
};

Moments ComputeMoments(const PointPairs& points) {
  Moments mo{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Eigen::Matrix3d::Zero()};
  for (const auto& p : points) {
    mo.b1_c_mm += p.b1_p_mm;
    mo.b2_c_mm += p.b2_p_mm;
  }
  mo.b1_c_mm /= static_cast<double>(points.size());
  mo.b2_c_mm /= static_cast<double>(points.size());
  for (const auto& p : points) {
    mo.m += (p.b1_p_mm - mo.b1_c_mm) * (p.b2_p_mm - mo.b2_c_mm).transpose();
  }
  return mo;
}

template <int kAngles>
void Refine(const PointPairs& points, const RotationFamily& family, Eigen::Vector3d& angles,
            Eigen::Vector3d& t_mm, SolverSummary& summary) {
  double a[3] = {angles[0], angles[1], angles[2]};
  double t[3] = {t_mm[0], t_mm[1], t_mm[2]};
  ceres::Problem problem;
  for (const auto& p : points) {
    problem.AddResidualBlock(PointResidual<kAngles>::Create(family, p.b1_p_mm, p.b2_p_mm), nullptr,
                             a, t);
  }
  ceres::Solver::Summary s;
  ceres::Solve(PolishOptions(), &problem, &s);
  summary.iterations = static_cast<int>(s.iterations.size());
  summary.initial_cost = s.initial_cost;
  summary.final_cost = s.final_cost;
  summary.converged = s.termination_type == ceres::CONVERGENCE;
  summary.report = s.BriefReport();
  // The start is already the global optimum; keep the refinement only when
  // it is at least as good (it removes the last rounding of the 1-D search).
  if (s.IsSolutionUsable() && s.final_cost <= s.initial_cost) {
    angles = Eigen::Vector3d(a[0], a[1], a[2]);
    t_mm = Eigen::Vector3d(t[0], t[1], t[2]);
  }
}

class OptimalEstimator final : public Estimator {
 public:
  EstimatorKind kind() const override { return EstimatorKind::kOptimal; }

  Status Validate(const Problem& problem) const override {
    return ValidateForFamily(problem.points, problem.model.family);
  }

  StatusOr<Solution> Solve(const Problem& problem) const override {
    if (Status s = Validate(problem); !s.ok()) return s;
    const RotationFamily& family = problem.model.family;
    const Moments mo = ComputeMoments(problem.points);
    const FamilyFit fit = BestRotationInFamily(family, mo.m);
    if (!fit.determined) {
      return FailedPrecondition(ErrorKind::kDegenerateGeometry,
                                "the points do not determine the rotation of the " +
                                    family.Describe() +
                                    " model; spread the handclasp positions in 3-D");
    }
    Solution solution;
    solution.model = problem.model;
    solution.estimator = kind();
    solution.free_parameters = family.free_parameters();

    Eigen::Vector3d angles = fit.angles_rad;
    Eigen::Vector3d t_mm = mo.b1_c_mm - fit.rotation * mo.b2_c_mm;
    switch (family.kind) {
      case FamilyKind::kAboutZ:
        solution.summary.method = "closed form (2-D Procrustes about z)";
        solution.summary.report = "closed form";
        break;
      case FamilyKind::kFree:
        solution.summary.method = "closed form (Kabsch SVD with reflection fix)";
        solution.summary.report = "closed form";
        break;
      case FamilyKind::kKnownTilt:
        solution.summary.method =
            "closed form in phi + global 1-D search over psi + Ceres Levenberg-Marquardt";
        Refine<2>(problem.points, family, angles, t_mm, solution.summary);
        break;
    }
    solution.b1_R_b2 =
        family.kind == FamilyKind::kFree ? fit.rotation : family.Rotation(angles.data());
    solution.b1_t_b2_mm =
        family.kind == FamilyKind::kKnownTilt ? t_mm : mo.b1_c_mm - solution.b1_R_b2 * mo.b2_c_mm;
    ComputeResiduals(problem.points, solution);
    return solution;
  }
};

}  // namespace

std::unique_ptr<Estimator> MakeOptimalEstimator() { return std::make_unique<OptimalEstimator>(); }

}  // namespace handclasp::internal
