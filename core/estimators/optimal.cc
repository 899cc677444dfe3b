// `optimal`: the global least-squares fit over the rotation family.
#include <cmath>
#include <memory>

#include "core/estimator.h"
#include "core/estimators/estimators.h"
#include "core/estimators/family_cost.h"
#include "core/family_fit.h"
#include "core/rotation.h"
#include "core/validation.h"

namespace handclasp::internal {
namespace {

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
  RecordSummary(s, summary);
  // The start is already the global optimum; keep the refinement only when
  // it is at least as good (it removes the last rounding of the 1-D search).
  if (s.IsSolutionUsable() && s.final_cost <= s.initial_cost) {
    angles = Eigen::Vector3d(a[0], a[1], a[2]);
    t_mm = Eigen::Vector3d(t[0], t[1], t[2]);
  }
}

// The SO(3) fit with a soft tilt prior, started from the constrained optimum.
// Points are weighted by the residual scale so that the prior's sigma means
// what it says.
Status ApplyTiltPrior(const Problem& problem, Solution& solution) {
  const RotationFamily& family = problem.model.family;
  const int n = static_cast<int>(problem.points.size());
  const double dof = 3.0 * n - family.free_parameters();
  double sigma_r_mm = 0;
  if (problem.options.sigma_mm) {
    sigma_r_mm = std::sqrt(2.0) * *problem.options.sigma_mm;
  } else if (dof > 0) {
    sigma_r_mm = std::sqrt(solution.rss_mm2 / dof);
  }
  if (!(sigma_r_mm > 0)) {
    return FailedPrecondition(ErrorKind::kTooFewPoints,
                              "--tilt-sigma-deg weighs the tilt against the point errors, which "
                              "these points cannot estimate: add points or give --sigma-mm");
  }
  const RotationFamily free_family = RotationFamily::Free();
  Eigen::Vector3d w = RotationVectorFromMatrix(solution.b1_R_b2);
  Eigen::Vector3d t = solution.b1_t_b2_mm;
  ceres::Problem ceres_problem;
  for (const auto& p : problem.points) {
    ceres_problem.AddResidualBlock(
        PointResidual<3>::Create(free_family, p.b1_p_mm, p.b2_p_mm),
        new ceres::ScaledLoss(nullptr, 1.0 / (sigma_r_mm * sigma_r_mm), ceres::TAKE_OWNERSHIP),
        w.data(), t.data());
  }
  ceres_problem.AddResidualBlock(
      TiltPriorResidual::Create(family, DegToRad(*problem.options.tilt_sigma_deg)), nullptr,
      w.data());
  ceres::Solver::Options options = PolishOptions();
  options.gradient_tolerance = 1e-12;  // costs are now unitless (~n)
  ceres::Solver::Summary s;
  ceres::Solve(options, &ceres_problem, &s);
  if (!s.IsSolutionUsable()) {
    // Valid options the data cannot honour (the weights of prior and points
    // too far apart), not a bug: FAILED_PRECONDITION, exit 3.
    return FailedPrecondition(ErrorKind::kBadOption,
                              "the fit with the tilt prior failed (" + s.BriefReport() +
                                  "): the prior and the point errors differ too much; use a larger "
                                  "--tilt-sigma-deg, or leave it out to keep the tilt exact");
  }
  solution.b1_R_b2 = MatrixFromRotationVector(w);
  solution.b1_t_b2_mm = t;
  solution.tilt_prior = true;
  solution.free_parameters = free_family.free_parameters();
  solution.summary.method +=
      " + SO(3) fit with a " + std::to_string(*problem.options.tilt_sigma_deg) + " deg tilt prior";
  solution.summary.iterations += static_cast<int>(s.iterations.size());
  solution.summary.converged = s.termination_type == ceres::CONVERGENCE;
  solution.summary.report = s.BriefReport();
  return Status::Ok();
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
    const PointMoments mo = ComputeMoments(problem.points);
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
    if (problem.options.tilt_sigma_deg && family.kind != FamilyKind::kFree) {
      if (Status s = ApplyTiltPrior(problem, solution); !s.ok()) return s;
      ComputeResiduals(problem.points, solution);
    }
    return solution;
  }
};

}  // namespace

std::unique_ptr<Estimator> MakeOptimalEstimator() { return std::make_unique<OptimalEstimator>(); }

}  // namespace handclasp::internal
