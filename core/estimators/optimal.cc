// `optimal`: the global least-squares fit over the rotation family.
#include <cmath>
#include <cstdint>
#include <memory>

#include "core/estimator.h"
#include "core/estimators/estimators.h"
#include "core/estimators/family_cost.h"
#include "core/family_fit.h"
#include "core/rotation.h"
#include "core/tolerances.h"
#include "core/validation.h"

namespace handclasp::internal {
namespace {

// What Ceres works on: the points themselves, or for large sets the three
// equivalent centred pairs of their moments (family_fit.h), whose least-squares
// problem in R has the same minimiser at O(1) cost per iteration. With the
// pairs the translation is not a parameter: t = c1 - R c2 is optimal for
// every R.
bool UseEquivalentPairs(const PointPairs& points) {
  return static_cast<int>(points.size()) > tol::kPointResidualsMaxPoints;
}

template <int kAngles>
Status Refine(const PointPairs& points, const PointMoments& mo, const RotationFamily& family,
              Eigen::Vector3d& angles, Eigen::Vector3d& t_mm, SolverSummary& summary,
              StopPoller& stop) {
  const bool equivalent = UseEquivalentPairs(points);
  const PointPairs pairs = equivalent ? EquivalentPairs(mo) : PointPairs();
  double a[3] = {angles[0], angles[1], angles[2]};
  double t[3] = {equivalent ? 0.0 : t_mm[0], equivalent ? 0.0 : t_mm[1],
                 equivalent ? 0.0 : t_mm[2]};
  ceres::Problem problem;
  for (const auto& p : equivalent ? pairs : points) {
    problem.AddResidualBlock(PointResidual<kAngles>::Create(family, p.b1_p_mm, p.b2_p_mm), nullptr,
                             a, t);
    if (Status s = stop.Tick(); !s.ok()) return s;
  }
  if (equivalent) problem.SetParameterBlockConstant(t);  // centred pairs: t = 0
  ceres::Solver::Options options = PolishOptions();
  StopCallback callback(stop);
  options.callbacks.push_back(&callback);
  ceres::Solver::Summary s;
  ceres::Solve(options, &problem, &s);
  if (stop.stopped()) return stop.status();
  RecordSummary(s, summary);
  if (equivalent) {
    // Report Ceres' costs as 0.5 * RSS of the points, as for the small sets.
    const double offset = 0.5 * EquivalentPairsOffset_mm2(mo);
    summary.initial_cost += offset;
    summary.final_cost += offset;
  }
  // The start is already the global optimum; keep the refinement only when
  // it is at least as good (it removes the last rounding of the 1-D search).
  if (s.IsSolutionUsable() && s.final_cost <= s.initial_cost) {
    angles = Eigen::Vector3d(a[0], a[1], a[2]);
    t_mm = equivalent ? Eigen::Vector3d(mo.b1_c_mm - family.Rotation(a) * mo.b2_c_mm)
                      : Eigen::Vector3d(t[0], t[1], t[2]);
  }
  return Status::Ok();
}

// The SO(3) fit with a soft tilt prior, started from the constrained optimum.
// Points are weighted by the residual scale so that the prior's sigma means
// what it says.
Status ApplyTiltPrior(const ProblemView& problem, Solution& solution, StopPoller& stop) {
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
  const bool equivalent = UseEquivalentPairs(problem.points);
  const PointMoments mo = equivalent ? ComputeMoments(problem.points) : PointMoments();
  const PointPairs pairs = equivalent ? EquivalentPairs(mo) : PointPairs();
  Eigen::Vector3d w = RotationVectorFromMatrix(solution.b1_R_b2);
  Eigen::Vector3d t = equivalent ? Eigen::Vector3d::Zero() : solution.b1_t_b2_mm;
  ceres::Problem ceres_problem;
  for (const auto& p : equivalent ? pairs : problem.points) {
    ceres_problem.AddResidualBlock(
        PointResidual<3>::Create(free_family, p.b1_p_mm, p.b2_p_mm),
        new ceres::ScaledLoss(nullptr, 1.0 / (sigma_r_mm * sigma_r_mm), ceres::TAKE_OWNERSHIP),
        w.data(), t.data());
    if (Status s = stop.Tick(); !s.ok()) return s;
  }
  if (equivalent) ceres_problem.SetParameterBlockConstant(t.data());  // centred pairs
  ceres_problem.AddResidualBlock(
      TiltPriorResidual::Create(family, DegToRad(*problem.options.tilt_sigma_deg)), nullptr,
      w.data());
  ceres::Solver::Options options = PolishOptions();
  options.gradient_tolerance = 1e-12;  // costs are now unitless (~n)
  StopCallback callback(stop);
  options.callbacks.push_back(&callback);
  ceres::Solver::Summary s;
  ceres::Solve(options, &ceres_problem, &s);
  if (stop.stopped()) return stop.status();
  if (!s.IsSolutionUsable()) {
    // Valid options the data cannot honour (the weights of prior and points
    // too far apart), not a bug: FAILED_PRECONDITION, exit 3.
    return FailedPrecondition(ErrorKind::kBadOption,
                              "the fit with the tilt prior failed (" + s.BriefReport() +
                                  "): the prior and the point errors differ too much; use a larger "
                                  "--tilt-sigma-deg, or leave it out to keep the tilt exact");
  }
  solution.b1_R_b2 = MatrixFromRotationVector(w);
  solution.b1_t_b2_mm =
      equivalent ? Eigen::Vector3d(mo.b1_c_mm - solution.b1_R_b2 * mo.b2_c_mm) : t;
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
    StopPoller stop(problem.stop);
    return SolveOptimal(problem, stop);
  }
};

}  // namespace

StatusOr<Solution> SolveOptimal(const ProblemView& problem, StopPoller& stop) {
  if (Status s = stop.Poll(); !s.ok()) return s;
  const RotationFamily& family = problem.model.family;
  const PointMoments mo = ComputeMoments(problem.points);
  if (Status s = stop.Tick(static_cast<std::int64_t>(problem.points.size())); !s.ok()) return s;
  const FamilyFit fit = BestRotationInFamily(family, mo.m);
  if (!fit.determined) {
    return FailedPrecondition(ErrorKind::kDegenerateGeometry,
                              "the points do not determine the rotation of the " +
                                  family.Describe() +
                                  " model; spread the handclasp positions in 3-D");
  }
  Solution solution;
  solution.model = problem.model;
  solution.estimator = EstimatorKind::kOptimal;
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
          UseEquivalentPairs(problem.points)
              ? "closed form in phi + global 1-D search over psi + Ceres Levenberg-Marquardt "
                "on the moments' equivalent pairs"
              : "closed form in phi + global 1-D search over psi + Ceres Levenberg-Marquardt";
      if (Status s = Refine<2>(problem.points, mo, family, angles, t_mm, solution.summary, stop);
          !s.ok()) {
        return s;
      }
      break;
  }
  solution.b1_R_b2 =
      family.kind == FamilyKind::kFree ? fit.rotation : family.Rotation(angles.data());
  solution.b1_t_b2_mm =
      family.kind == FamilyKind::kKnownTilt ? t_mm : mo.b1_c_mm - solution.b1_R_b2 * mo.b2_c_mm;
  ComputeResiduals(problem.points, solution);
  if (problem.options.tilt_sigma_deg && family.kind != FamilyKind::kFree) {
    if (Status s = ApplyTiltPrior(problem, solution, stop); !s.ok()) return s;
    ComputeResiduals(problem.points, solution);
  }
  if (Status s = stop.Poll(); !s.ok()) return s;
  return solution;
}

std::unique_ptr<Estimator> MakeOptimalEstimator() { return std::make_unique<OptimalEstimator>(); }

}  // namespace handclasp::internal
