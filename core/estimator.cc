#include "core/estimator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "core/estimators/estimators.h"
#include "core/rotation.h"
#include "core/tolerances.h"
#include "core/validation.h"

namespace handclasp {

namespace {

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

}  // namespace

namespace internal {

// The robust fit's outliers in plain words: one warning each when there are
// few; else one summary against what chance alone leaves out at the
// threshold (on a clean set of thousands of points the 99.5% threshold leaves
// out ~0.5% of good points by construction), naming the worst few.
void WarnAboutOutliers(const Solution& solution, std::vector<std::string>& warnings) {
  const RobustInfo& info = *solution.robust;
  const int n = static_cast<int>(solution.residuals_mm.size());
  const int left_out = static_cast<int>(solution.outliers.size());
  const auto times_scale = [&](int i) { return solution.residuals_mm[i] / info.scale_mm; };
  if (left_out <= tol::kMaxOutlierWarnings) {
    for (int i : solution.outliers) {
      warnings.push_back("point " + std::to_string(i + 1) +
                         " left out as an outlier: its residual " + Num(solution.residuals_mm[i]) +
                         " mm is " + Num(times_scale(i)) + " times the scale (" +
                         Num(info.scale_mm) + " mm), beyond the threshold " +
                         Num(info.threshold_mm) + " mm; re-measure it");
    }
  } else {
    std::string worst;
    for (int i : info.worst_outliers) {
      if (!worst.empty()) worst += ", ";
      worst += "point " + std::to_string(i + 1) + " (" + Num(solution.residuals_mm[i]) + " mm, " +
               Num(times_scale(i)) + "x)";
    }
    char chance[160];
    std::snprintf(chance, sizeof chance,
                  "chance alone leaves out about %.0f of %d good points at that threshold "
                  "(at most %d in %g%% of sets)",
                  info.expected_by_chance, n, info.chance_upper_bound,
                  100 * tol::kChanceOutlierLevel);
    const bool beyond_chance = left_out > info.chance_upper_bound;
    warnings.push_back(std::to_string(left_out) + " of " + std::to_string(n) +
                       " points left out as outliers (residual beyond the threshold " +
                       Num(info.threshold_mm) + " mm, " + Num(info.threshold_mm / info.scale_mm) +
                       " times the scale " + Num(info.scale_mm) + " mm); " + chance +
                       (beyond_chance ? ", so some of them are really bad: re-measure the worst"
                                      : ", so they may well be good points") +
                       "; the worst: " + worst + "; every outlier is listed in the outliers");
  }
  if (4 * left_out > n) {
    warnings.push_back(std::to_string(left_out) + " of " + std::to_string(n) +
                       " points were left out: that many outliers usually means the model does "
                       "not fit the data (check the declared mounts, e.g. with --mount general)");
  }
}

}  // namespace internal

namespace {

// Uncertainty, diagnostics and warnings, on the points the fit used. The
// points passed the estimator's validation in Solve(); nothing here checks
// them again.
Status Finish(const Problem& problem, Solution& solution, StopPoller& stop) {
  if (Status s = stop.Poll(); !s.ok()) return s;
  const PointPairs& points = problem.points;
  std::vector<bool> use(points.size(), true);
  for (int i : solution.outliers) use[i] = false;

  const RotationFamily family = solution.tilt_prior ? RotationFamily::Free() : problem.model.family;
  Eigen::MatrixXd prior;
  if (solution.tilt_prior) {
    prior = TiltPriorPrecision(problem.model.family, solution.b1_R_b2,
                               DegToRad(*problem.options.tilt_sigma_deg));
  }
  solution.uncertainty =
      ComputeUncertainty(family, points, use, solution.b1_R_b2, solution.rss_mm2,
                         problem.options.sigma_mm, solution.tilt_prior ? &prior : nullptr, &stop);
  if (stop.stopped()) return stop.status();

  std::vector<bool> check_use;  // the installation check's points; see Diagnose
  if (solution.robust) {
    internal::WarnAboutOutliers(solution, solution.warnings);
    if (problem.model.family.kind != FamilyKind::kFree) {
      Model free_model = problem.model;
      free_model.family = RotationFamily::Free();

      // The coordinates are checked; an SO(3) fit needs the points off a line.
      if (ValidateGeometryForFamily(points, free_model.family).ok()) {
        const auto free_fit =
            internal::SolveRobust(internal::ProblemView{points, free_model, problem.options}, stop);
        if (stop.stopped()) return stop.status();
        if (free_fit.ok()) {
          check_use.assign(points.size(), true);
          for (int i : free_fit->outliers) check_use[i] = false;
        }
      }
    }
  }
  if (!solution.uncertainty.available) {
    solution.warnings.push_back("no redundancy to estimate the measurement error (3n - k = " +
                                std::to_string(static_cast<int>(solution.uncertainty.dof)) +
                                "): the intervals need more points or an a-priori --sigma-mm");
  }
  auto diagnostics = Diagnose(points, problem.model, use, check_use, solution.b1_R_b2,
                              problem.options.sigma_mm, solution.warnings, stop);
  if (!diagnostics.ok()) return diagnostics.status();
  solution.diagnostics = std::move(diagnostics).value();
  return stop.Poll();
}

}  // namespace

StatusOr<EstimatorKind> ParseEstimatorKind(std::string_view name) {
  if (name == "optimal") return EstimatorKind::kOptimal;
  if (name == "paper") return EstimatorKind::kPaper;
  if (name == "robust") return EstimatorKind::kRobust;
  if (name == "auto") return EstimatorKind::kAuto;
  return InvalidArgument(ErrorKind::kBadOption, "unknown method '" + std::string(name) +
                                                    "' (use auto, optimal, robust or paper)");
}

std::string_view EstimatorName(EstimatorKind kind) {
  switch (kind) {
    case EstimatorKind::kOptimal:
      return "optimal";
    case EstimatorKind::kPaper:
      return "paper";
    case EstimatorKind::kRobust:
      return "robust";
    case EstimatorKind::kAuto:
      return "auto";
  }
  return "?";
}

std::unique_ptr<Estimator> MakeEstimator(EstimatorKind kind) {
  switch (kind) {
    case EstimatorKind::kPaper:
      return internal::MakePaperEstimator();
    case EstimatorKind::kRobust:
      return internal::MakeRobustEstimator();
    case EstimatorKind::kOptimal:
    case EstimatorKind::kAuto:
      break;
  }
  return internal::MakeOptimalEstimator();
}

Status ValidateOptions(const SolveOptions& options) {
  if (options.sigma_mm &&
      !(std::isfinite(*options.sigma_mm) && *options.sigma_mm >= tol::kMinSigma_mm &&
        *options.sigma_mm <= tol::kMaxSigma_mm)) {
    return InvalidArgument(ErrorKind::kBadOption,
                           "--sigma-mm must be a number of millimetres from 1e-6 to 1000");
  }
  if (options.tilt_sigma_deg && !(std::isfinite(*options.tilt_sigma_deg) &&
                                  *options.tilt_sigma_deg >= tol::kMinTiltSigma_deg &&
                                  *options.tilt_sigma_deg <= tol::kMaxTiltSigma_deg)) {
    return InvalidArgument(ErrorKind::kBadOption,
                           "--tilt-sigma-deg must be a number of degrees from 1e-6 to 90 (for a "
                           "tilt known better than 1e-6 deg leave it out: the tilt is then exact)");
  }
  return Status::Ok();
}

EstimatorKind ResolveEstimator(const Problem& problem, EstimatorKind kind) {
  if (kind != EstimatorKind::kAuto) return kind;
  const int extra = static_cast<int>(problem.points.size()) - MinimumPoints(problem.model.family);
  return extra >= tol::kRobustExtraPoints ? EstimatorKind::kRobust : EstimatorKind::kOptimal;
}

namespace internal {

StatusOr<Solution> SolveValidated(EstimatorKind kind, const ProblemView& problem,
                                  StopPoller& stop) {
  switch (kind) {
    case EstimatorKind::kPaper:
      return SolvePaper(problem, stop);
    case EstimatorKind::kRobust:
      return SolveRobust(problem, stop);
    case EstimatorKind::kOptimal:
    case EstimatorKind::kAuto:
      break;
  }
  return SolveOptimal(problem, stop);
}

}  // namespace internal

StatusOr<Solution> Solve(const Problem& problem, EstimatorKind kind) {
  StopPoller stop(problem.stop);
  if (Status s = stop.Poll(); !s.ok()) return s;
  if (Status s = ValidateOptions(problem.options); !s.ok()) return s;
  const EstimatorKind resolved = ResolveEstimator(problem, kind);
  if (resolved == EstimatorKind::kPaper && problem.options.tilt_sigma_deg) {
    return InvalidArgument(ErrorKind::kBadOption,
                           "--tilt-sigma-deg works with the optimal and robust methods, not "
                           "paper (the paper's constraint is exact)");
  }
  // Validated once here; the estimator, its refits, the installation check
  // and the diagnostics rely on it.
  if (Status s = MakeEstimator(resolved)->Validate(problem); !s.ok()) return s;
  if (Status s = stop.Poll(); !s.ok()) return s;
  auto solution = internal::SolveValidated(resolved, problem, stop);
  if (!solution.ok()) return solution;
  if (Status s = Finish(problem, *solution, stop); !s.ok()) return s;
  return solution;
}

void ComputeResiduals(const PointPairs& points, Solution& solution) {
  solution.residuals_mm.clear();
  solution.residuals_mm.reserve(points.size());
  solution.rss_mm2 = 0;
  solution.max_residual_mm = 0;
  for (const auto& p : points) {
    const double r = (p.b1_p_mm - solution.b1_R_b2 * p.b2_p_mm - solution.b1_t_b2_mm).norm();
    solution.residuals_mm.push_back(r);
    solution.rss_mm2 += r * r;
    solution.max_residual_mm = std::max(solution.max_residual_mm, r);
  }
  solution.points_used = static_cast<int>(points.size());
  solution.rms_mm =
      points.empty() ? 0.0 : std::sqrt(solution.rss_mm2 / static_cast<double>(points.size()));
}

}  // namespace handclasp
