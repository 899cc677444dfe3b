// SolveWithTools: validation, the estimators of the joint problem, and the
// Solution they fill (core/tool_fit.h).
#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/estimators/estimators.h"
#include "core/family_fit.h"
#include "core/rotation.h"
#include "core/stats.h"
#include "core/tolerances.h"
#include "core/tool_fit.h"
#include "core/tool_fit/joint.h"
#include "core/validation.h"

namespace handclasp {

PointPairs TipPoints(const FlangePoseList& poses, const Eigen::Vector3d& tool1_mm,
                     const Eigen::Vector3d& tool2_mm) {
  PointPairs points;
  points.reserve(poses.size());
  for (const auto& p : poses) {
    points.push_back({TipPoint(p.b1_flange, tool1_mm), TipPoint(p.b2_flange, tool2_mm)});
  }
  return points;
}

StatusOr<ToolProblem> ToolProblemFromTips(
    const PointPairs& tips, const std::array<std::vector<std::optional<Pose>>, 2>& flange,
    const std::array<bool, 2>& estimate) {
  ToolProblem problem;
  for (size_t i = 0; i < tips.size(); ++i) {
    FlangePoses poses;
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector3d& tip = k == 0 ? tips[i].b1_p_mm : tips[i].b2_p_mm;
      Pose& pose = k == 0 ? poses.b1_flange : poses.b2_flange;
      pose.position_mm = tip;
      problem.tools[k].estimate = estimate[k];
      if (!estimate[k]) continue;
      const std::string robot = std::to_string(k + 1);
      if (i >= flange[k].size() || !flange[k][i]) {
        return Status::Error(StatusCode::kFailedPrecondition, ErrorKind::kBadOption,
                             "robot " + robot + "'s flange pose is missing", static_cast<int>(i),
                             "robot" + robot + "_pose");
      }
      pose = *flange[k][i];
      const Eigen::Vector3d tool_mm = pose.rotation.transpose() * (tip - pose.position_mm);
      if (i == 0) {
        problem.tools[k].nominal_mm = tool_mm;
      } else if ((tool_mm - problem.tools[k].nominal_mm).norm() > 1e-6) {
        return Status::Error(StatusCode::kFailedPrecondition, ErrorKind::kBadOption,
                             "its robot " + robot +
                                 " tip was computed with another tool offset than the first "
                                 "handclasp's; estimating the offset needs one nominal offset",
                             static_cast<int>(i), "tool" + robot);
      }
    }
    problem.poses.push_back(poses);
  }
  return problem;
}

int MinimumToolPoints(const RotationFamily& family, int estimated_tools) {
  const int unknowns = family.free_parameters() + 3 * estimated_tools;
  return std::max(MinimumPoints(family), (unknowns + 1 + 2) / 3);
}

namespace {

using tool_fit::JointData;
using tool_fit::JointFit;
using tool_fit::Unknowns;

bool InRange(const Eigen::Vector3d& v) {
  return v.allFinite() && v.cwiseAbs().maxCoeff() <= tol::kMaxAbsCoordinate_mm;
}

Status ValidateToolProblem(const ToolProblem& problem, int estimated) {
  if (Status s = ValidateOptions(problem.options); !s.ok()) return s;
  for (int k = 0; k < 2; ++k) {
    const ToolOption& t = problem.tools[k];
    const std::string robot = std::to_string(k + 1);
    if (!InRange(t.nominal_mm)) {
      return InvalidArgument(ErrorKind::kBadOption, "the nominal tool " + robot +
                                                        " offset must be finite and at most "
                                                        "100000 mm in each axis");
    }
    if (t.prior_sigma_mm &&
        !(std::isfinite(*t.prior_sigma_mm) && *t.prior_sigma_mm >= tol::kMinToolSigma_mm &&
          *t.prior_sigma_mm <= tol::kMaxSigma_mm)) {
      return InvalidArgument(ErrorKind::kBadOption,
                             "the tool " + robot +
                                 " prior standard deviation must be from 0.001 to 1000 mm (for "
                                 "an offset known better, do not estimate it)");
    }
  }
  if (estimated > 0 && problem.options.tilt_sigma_deg) {
    return InvalidArgument(ErrorKind::kBadOption,
                           "a tilt prior and estimated tool offsets cannot be combined yet: "
                           "leave out the tilt prior (the declared tilt is then exact)");
  }
  for (size_t i = 0; i < problem.poses.size(); ++i) {
    const FlangePoses& p = problem.poses[i];
    for (int k = 0; k < 2; ++k) {
      const Pose& pose = k == 0 ? p.b1_flange : p.b2_flange;
      const std::string where =
          "point " + std::to_string(i + 1) + ": robot " + std::to_string(k + 1) + "'s flange ";
      if (!InRange(pose.position_mm)) {
        return InvalidArgument(ErrorKind::kOutOfRange,
                               where + "position must be finite and at most 100000 mm per axis",
                               static_cast<int>(i));
      }
      if (!pose.rotation.allFinite() || !IsRotation(pose.rotation)) {
        return InvalidArgument(ErrorKind::kNonFinite, where + "orientation is not a rotation",
                               static_cast<int>(i));
      }
    }
  }
  const int n = static_cast<int>(problem.poses.size());
  const int minimum = MinimumToolPoints(problem.model.family, estimated);
  if (n < minimum) {
    return FailedPrecondition(ErrorKind::kTooFewPoints,
                              "estimating " + std::to_string(estimated) + " tool offset" +
                                  (estimated == 1 ? "" : "s") + " with the " +
                                  problem.model.family.Describe() + " model needs at least " +
                                  std::to_string(minimum) + " handclasps with flange poses; " +
                                  std::to_string(n) + " given");
  }
  return ValidateForFamily(
      TipPoints(problem.poses, problem.tools[0].nominal_mm, problem.tools[1].nominal_mm),
      problem.model.family);
}

double ResidualSumOfSquares(const JointData& data, const std::vector<char>& use,
                            const JointFit& fit) {
  double rss = 0;
  for (int i = 0; i < data.size(); ++i) {
    if (use.empty() || use[i]) rss += tool_fit::JointResidual(data, i, fit).squaredNorm();
  }
  return rss;
}

// The base-only optimum on the nominal tips: one more start for the search.
Eigen::Matrix3d NominalRotation(const JointData& data, const std::vector<char>& use,
                                const RotationFamily& family) {
  PointPairs points;
  for (int i = 0; i < data.size(); ++i) {
    if (use.empty() || use[i]) points.push_back({data.q1_mm[i], data.q2_mm[i]});
  }
  return BestRotationInFamily(family, ComputeMoments(points).m).rotation;
}

// The prior weights lambda_k = s^2 / sigma_k^2 for a per-coordinate point
// error s.
Unknowns WithPriors(Unknowns u, const std::array<ToolOption, 2>& tools, double s_mm) {
  for (int k = 0; k < 2; ++k) {
    u.prior_weight[k] = u.estimate[k] && tools[k].prior_sigma_mm
                            ? s_mm * s_mm / (*tools[k].prior_sigma_mm * *tools[k].prior_sigma_mm)
                            : 0.0;
  }
  return u;
}

// The point error the priors are weighed against: the a-priori sigma, else
// the residual scale of the fit without the priors (of the nominal fit when
// that leaves no redundancy).
StatusOr<double> PointErrorForPriors(const ToolProblem& problem, const JointData& data,
                                     const std::vector<char>& use, const Unknowns& free,
                                     StopPoller& stop) {
  if (problem.options.sigma_mm) return std::sqrt(2.0) * *problem.options.sigma_mm;
  const RotationFamily& family = problem.model.family;
  const Eigen::Matrix3d start = NominalRotation(data, use, family);
  auto fit = tool_fit::GlobalJointFit(data, use, free, family, &start, stop);
  if (!fit.ok()) return fit.status();
  const int n =
      use.empty() ? data.size() : static_cast<int>(std::count(use.begin(), use.end(), char{1}));
  const double dof = 3.0 * n - family.free_parameters() - free.count();
  if (dof > 0) return std::sqrt(ResidualSumOfSquares(data, use, *fit) / dof);
  Unknowns none;
  const tool_fit::Profile nominal(data, use, none);
  const double base_dof = 3.0 * n - family.free_parameters();
  return std::sqrt(std::max(0.0, nominal.Evaluate(start).cost_mm2) / std::max(1.0, base_dof));
}

StatusOr<JointFit> OptimalJointFit(const ToolProblem& problem, const JointData& data,
                                   const std::vector<char>& use, const Unknowns& free,
                                   StopPoller& stop) {
  Unknowns unknowns = free;
  if (problem.tools[0].prior_sigma_mm || problem.tools[1].prior_sigma_mm) {
    auto s = PointErrorForPriors(problem, data, use, free, stop);
    if (!s.ok()) return s.status();
    unknowns = WithPriors(free, problem.tools, std::max(*s, tol::kMinRobustScale_mm));
  }
  const Eigen::Matrix3d start = NominalRotation(data, use, problem.model.family);
  return tool_fit::GlobalJointFit(data, use, unknowns, problem.model.family, &start, stop);
}

double Median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

struct RobustJointFit {
  JointFit fit;
  std::vector<char> inlier;
  RobustInfo info;
};

// Skipped least squares on the joint model: the start with the least median
// residual among the all-points fit and the fits leaving one point out (a
// single bad handclasp pulls the former, not the fit without it), then the
// chi(3) threshold on a median scale and the refit of the inliers, to a fixed
// point, as the base-only robust estimator does.
StatusOr<RobustJointFit> RobustFit(const ToolProblem& problem, const JointData& data,
                                   const Unknowns& free, StopPoller& stop) {
  const RotationFamily& family = problem.model.family;
  const int n = data.size();
  auto all = OptimalJointFit(problem, data, {}, free, stop);
  if (!all.ok()) return all.status();
  std::vector<int> leave_out(n);
  std::iota(leave_out.begin(), leave_out.end(), 0);
  if (n > tol::kToolRobustStarts) {
    std::mt19937_64 rng(0x7001 + n);  // deterministic: same input, same answer
    std::shuffle(leave_out.begin(), leave_out.end(), rng);
    leave_out.resize(tol::kToolRobustStarts);
  }
  JointFit best = *all;
  double best_score = Median(tool_fit::JointResidualNorms(data, best));
  const Unknowns start_unknowns = WithPriors(free, problem.tools, std::sqrt(best_score));
  for (int j : leave_out) {
    if (Status s = stop.Tick(n + 200); !s.ok()) return s;
    std::vector<char> use(n, 1);
    use[j] = 0;
    const tool_fit::Profile profile(data, use, start_unknowns);
    JointFit fit = tool_fit::PolishJointFit(profile, family, all->b1_R_b2);
    const double score = Median(tool_fit::JointResidualNorms(data, fit));
    if (score < best_score) {
      best_score = score;
      best = fit;
    }
  }

  const double chi3_median = std::sqrt(stats::ChiSquareQuantile(0.5, 3.0));
  const double chi3_cut = std::sqrt(stats::ChiSquareQuantile(tol::kOutlierQuantile, 3.0));
  const double k_params = family.free_parameters() + free.count();
  const int minimum = MinimumToolPoints(family, free.count() / 3);
  RobustJointFit out{best, std::vector<char>(n, 1), {}};
  std::vector<double> residuals = tool_fit::JointResidualNorms(data, best);
  std::vector<std::vector<char>> seen;
  for (int it = 0; it < tol::kRobustMaxIterations; ++it) {
    if (Status s = stop.Tick(n); !s.ok()) return s;
    const double scale = std::max(
        tol::kMinRobustScale_mm,
        Median(residuals) / chi3_median * std::sqrt(3.0 * n / std::max(1.0, 3.0 * n - k_params)));
    const double threshold = chi3_cut * scale;
    std::vector<char> next(n);
    int kept = 0;
    for (int i = 0; i < n; ++i) {
      next[i] = residuals[i] <= threshold ? 1 : 0;
      kept += next[i];
    }
    if (kept < minimum) break;
    const tool_fit::Profile profile(data, next, WithPriors(free, problem.tools, scale));
    JointFit fit = tool_fit::PolishJointFit(profile, family, out.fit.b1_R_b2);
    out.fit = fit;
    out.inlier = next;
    out.info.scale_mm = scale;
    out.info.threshold_mm = threshold;
    out.info.iterations = it + 1;
    residuals = tool_fit::JointResidualNorms(data, out.fit);
    if (std::find(seen.begin(), seen.end(), next) != seen.end()) break;
    seen.push_back(next);
  }
  // The final fit of the inliers by the global search (the refits above are
  // local polishes from the previous answer).
  auto final_fit = OptimalJointFit(problem, data, out.inlier, free, stop);
  if (!final_fit.ok()) return final_fit.status();
  out.fit = *final_fit;
  return out;
}

}  // namespace

StatusOr<Solution> SolveWithTools(const ToolProblem& problem, EstimatorKind kind) {
  StopPoller stop(problem.stop);
  if (Status s = stop.Poll(); !s.ok()) return s;
  Unknowns free;
  for (int k = 0; k < 2; ++k) free.estimate[k] = problem.tools[k].estimate;
  const int estimated = free.count() / 3;
  if (Status s = ValidateToolProblem(problem, estimated); !s.ok()) return s;
  if (estimated == 0) {
    Problem base(TipPoints(problem.poses, problem.tools[0].nominal_mm, problem.tools[1].nominal_mm),
                 problem.model, problem.options);
    base.stop = problem.stop;
    return Solve(base, kind);
  }
  const int n = static_cast<int>(problem.poses.size());
  const RotationFamily& family = problem.model.family;
  if (kind == EstimatorKind::kPaper) {
    return InvalidArgument(ErrorKind::kBadOption,
                           "tool offsets are estimated with the optimal, robust or auto methods, "
                           "not paper (the paper's model has no tool offsets)");
  }
  if (kind == EstimatorKind::kAuto) {
    kind = n - MinimumToolPoints(family, estimated) >= tol::kRobustExtraPoints
               ? EstimatorKind::kRobust
               : EstimatorKind::kOptimal;
  }
  const JointData data = tool_fit::MakeJointData(problem.poses, problem.tools[0].nominal_mm,
                                                 problem.tools[1].nominal_mm);

  Solution solution;
  solution.model = problem.model;
  solution.estimator = kind;
  JointFit fit;
  std::vector<char> use;
  if (kind == EstimatorKind::kRobust) {
    auto robust = RobustFit(problem, data, free, stop);
    if (!robust.ok()) return robust.status();
    fit = robust->fit;
    use = robust->inlier;
    solution.robust = robust->info;
  } else {
    auto optimal = OptimalJointFit(problem, data, {}, free, stop);
    if (!optimal.ok()) return optimal.status();
    fit = *optimal;
  }
  if (Status s = stop.Poll(); !s.ok()) return s;

  solution.b1_R_b2 = fit.b1_R_b2;
  solution.b1_t_b2_mm = fit.at.b1_t_b2_mm;
  const Eigen::Vector3d tool1_mm = problem.tools[0].nominal_mm + fit.at.d_mm[0];
  const Eigen::Vector3d tool2_mm = problem.tools[1].nominal_mm + fit.at.d_mm[1];
  const PointPairs tips = TipPoints(problem.poses, tool1_mm, tool2_mm);
  ComputeResiduals(tips, solution);
  std::vector<bool> use_bits(n, true);
  if (!use.empty()) {
    solution.rss_mm2 = 0;
    solution.max_residual_mm = 0;
    for (int i = 0; i < n; ++i) {
      if (!use[i]) {
        solution.outliers.push_back(i);
        use_bits[i] = false;
        continue;
      }
      solution.rss_mm2 += solution.residuals_mm[i] * solution.residuals_mm[i];
      solution.max_residual_mm = std::max(solution.max_residual_mm, solution.residuals_mm[i]);
    }
    solution.points_used = n - static_cast<int>(solution.outliers.size());
    solution.rms_mm = std::sqrt(solution.rss_mm2 / solution.points_used);
  }
  std::string tools_text = estimated == 2     ? "both tool offsets"
                           : free.estimate[0] ? "tool 1's offset"
                                              : "tool 2's offset";
  solution.summary.method = "joint fit of the base frame and " + tools_text +
                            ": exact linear profile over t and the offsets, global grid "
                            "search over " +
                            family.Describe() + " + damped Newton polish";
  if (kind == EstimatorKind::kRobust) {
    solution.summary.method =
        "least-median start over leave-one-out fits + chi(3) threshold on "
        "a median scale + " +
        solution.summary.method + " on the inliers";
  }
  solution.summary.iterations = 0;  // no Ceres: the profile's evaluations are in the report
  solution.summary.report = std::to_string(fit.evaluations) + " profile evaluations";
  solution.summary.final_cost = 0.5 * solution.rss_mm2;

  if (solution.robust) {
    internal::SummariseOutliers(solution, *solution.robust);
    internal::WarnAboutOutliers(solution, solution.warnings);
  }
  auto diagnostics = Diagnose(tips, problem.model, use_bits, {}, solution.b1_R_b2,
                              problem.options.sigma_mm, solution.warnings, stop);
  if (!diagnostics.ok()) return diagnostics.status();
  solution.diagnostics = std::move(diagnostics).value();
  // The intervals weigh the priors as the fit did.
  tool_fit::ReportJoint(data, use, problem.tools, family, fit, solution.rss_mm2,
                        problem.options.sigma_mm, solution);
  if (!solution.uncertainty.available) {
    solution.warnings.push_back("no redundancy to estimate the measurement error (3n - k = " +
                                std::to_string(static_cast<int>(solution.uncertainty.dof)) +
                                "): the intervals need more points or an a-priori sigma");
  }
  if (Status s = stop.Poll(); !s.ok()) return s;
  return solution;
}

}  // namespace handclasp
