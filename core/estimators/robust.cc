// `robust`: least-median start, chi(3) threshold on a median scale, ML refit
// on the inliers, iterated to a fixed point.
//
// Why this and not a Huber/Cauchy IRLS alone: with 12 points and a 5-DOF
// model, a soft loss started from the least-squares fit is pulled by 30-80 mm
// errors enough to keep them; a minimal-subset start does not see them, and
// a threshold from the chi distribution (not a naive MAD) separates 3-D
// residual norms cleanly. The final fit is the skipped-ML (hard-redescending
// loss) estimate: the `optimal` fit of the inliers, which costs nothing in
// efficiency on clean data.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/estimator.h"
#include "core/estimators/estimators.h"
#include "core/family_fit.h"
#include "core/stats.h"
#include "core/stop_poller.h"
#include "core/tolerances.h"
#include "core/validation.h"

namespace handclasp::internal {
namespace {

struct Fit {
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
};

// The closed/global optimum on a subset, without Ceres polish (fast enough
// for thousands of subsets; the final fit is polished).
bool FitSubset(const PointPairs& subset, const RotationFamily& family, Fit* fit) {
  const PointMoments mo = ComputeMoments(subset);
  const FamilyFit f = BestRotationInFamily(family, mo.m);
  if (!f.determined) return false;
  fit->r = f.rotation;
  fit->t = mo.b1_c_mm - f.rotation * mo.b2_c_mm;
  return true;
}

std::vector<double> ResidualNorms(const PointPairs& points, const Fit& fit) {
  std::vector<double> r(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    r[i] = (points[i].b1_p_mm - fit.r * points[i].b2_p_mm - fit.t).norm();
  }
  return r;
}

double KthSmallest(std::vector<double> v, size_t k) {
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// All k-subsets of n when there are few, else `limit` seeded random ones.
std::vector<std::vector<int>> MinimalSubsets(int n, int k) {
  double count = 1;
  for (int i = 0; i < k; ++i) count = count * (n - i) / (i + 1);
  std::vector<std::vector<int>> subsets;
  if (count <= tol::kMaxMinimalSubsets) {
    std::vector<int> idx(k);
    std::iota(idx.begin(), idx.end(), 0);
    while (true) {
      subsets.push_back(idx);
      int i = k - 1;
      while (i >= 0 && idx[i] == n - k + i) --i;
      if (i < 0) break;
      ++idx[i];
      for (int j = i + 1; j < k; ++j) idx[j] = idx[j - 1] + 1;
    }
    return subsets;
  }
  std::mt19937_64 rng(0x5eed + n);  // deterministic: same input, same answer
  std::vector<int> all(n);
  std::iota(all.begin(), all.end(), 0);
  for (int s = 0; s < tol::kMaxMinimalSubsets; ++s) {
    for (int i = 0; i < k; ++i) {
      std::uniform_int_distribution<int> pick(i, n - 1);
      std::swap(all[i], all[pick(rng)]);
    }
    subsets.emplace_back(all.begin(), all.begin() + k);
  }
  return subsets;
}

// The points the minimal-subset fits are scored on: all of them for small
// sets (so those are scored exactly as always), else a seeded random
// subsample of tol::kRobustScoreSample, without repetition, in input order.
// The LMedS score is a median, which a random 1000-point sample estimates to a
// few per cent: enough to rank candidate starts, at a cost that no longer grows
// with n (2000 subsets x n residuals was 2e8 at 100,000 points).
PointPairs ScoringSample(const PointPairs& points) {
  const int n = static_cast<int>(points.size());
  if (n <= tol::kRobustScoreSample) return points;
  std::mt19937_64 rng(0x5a3b1e + n);  // deterministic: same input, same answer
  std::vector<int> all(n);
  std::iota(all.begin(), all.end(), 0);
  for (int i = 0; i < tol::kRobustScoreSample; ++i) {
    std::uniform_int_distribution<int> pick(i, n - 1);
    std::swap(all[i], all[pick(rng)]);
  }
  std::sort(all.begin(), all.begin() + tol::kRobustScoreSample);
  PointPairs sample;
  sample.reserve(tol::kRobustScoreSample);
  for (int i = 0; i < tol::kRobustScoreSample; ++i) sample.push_back(points[all[i]]);
  return sample;
}

}  // namespace

// What chance alone leaves out, and the worst outliers (RobustInfo).
void SummariseOutliers(const Solution& solution, RobustInfo& info) {
  const int n = static_cast<int>(solution.residuals_mm.size());
  const double p = 1.0 - tol::kOutlierQuantile;
  // Rounded to 1e-9: 1 - 0.995 is 0.005 plus a rounding error that would
  // show in the JSON (500.00000000000045).
  info.expected_by_chance = std::round(p * n * 1e9) / 1e9;
  info.chance_upper_bound = stats::BinomialQuantile(tol::kChanceOutlierLevel, n, p);
  std::vector<int> worst = solution.outliers;
  const size_t keep = std::min<size_t>(worst.size(), tol::kOutlierExamples);
  const auto larger = [&solution](int a, int b) {
    const double ra = solution.residuals_mm[a], rb = solution.residuals_mm[b];
    return ra != rb ? ra > rb : a < b;
  };
  std::partial_sort(worst.begin(), worst.begin() + static_cast<std::ptrdiff_t>(keep), worst.end(),
                    larger);
  worst.resize(keep);
  info.worst_outliers = std::move(worst);
}

namespace {

class RobustEstimator final : public Estimator {
 public:
  EstimatorKind kind() const override { return EstimatorKind::kRobust; }

  Status Validate(const Problem& problem) const override {
    return ValidateForFamily(problem.points, problem.model.family);
  }

  StatusOr<Solution> Solve(const Problem& problem) const override {
    if (Status s = Validate(problem); !s.ok()) return s;
    StopPoller stop(problem.stop);
    return SolveRobust(problem, stop);
  }
};

}  // namespace

StatusOr<Solution> SolveRobust(const ProblemView& problem, StopPoller& stop) {
  if (Status s = stop.Poll(); !s.ok()) return s;
  const PointPairs& points = problem.points;
  const RotationFamily& family = problem.model.family;
  const int n = static_cast<int>(points.size());
  const int k_min = MinimumPoints(family);

  // Too little redundancy to tell an outlier from the rest: plain optimal.
  if (n - k_min < 2) {
    auto solution = SolveOptimal(problem, stop);
    if (solution.ok()) solution->estimator = EstimatorKind::kRobust;
    return solution;
  }

  // 1. Least-median start over minimal subsets, scored on ScoringSample.
  const PointPairs sample = ScoringSample(points);
  const int m = static_cast<int>(sample.size());
  const size_t h = static_cast<size_t>((m + k_min + 1) / 2) - 1;  // LMedS coverage
  Fit best{};
  double best_score = INFINITY;
  for (const auto& subset : MinimalSubsets(n, k_min)) {
    // One subset costs about m residuals plus a closed-form or 1-D fit.
    if (Status s = stop.Tick(m + tol::kTiltSearchGrid); !s.ok()) return s;
    PointPairs sub;
    for (int i : subset) sub.push_back(points[i]);
    if (!ValidateGeometryForFamily(sub, family).ok()) continue;
    Fit fit;
    if (!FitSubset(sub, family, &fit)) continue;
    const double score = KthSmallest(ResidualNorms(sample, fit), h);
    if (score < best_score) {
      best_score = score;
      best = fit;
    }
  }
  if (!std::isfinite(best_score)) return SolveOptimal(problem, stop);

  // 2. Iterate: scale from the median residual, chi(3) threshold, ML refit
  //    of the inliers, until the inlier set stops changing (at most
  //    tol::kRobustMaxIterations refits, each O(n)).
  const double chi3_median = std::sqrt(stats::ChiSquareQuantile(0.5, 3.0));
  const double chi3_cut = std::sqrt(stats::ChiSquareQuantile(tol::kOutlierQuantile, 3.0));
  const double k_params = family.free_parameters();
  std::vector<double> residuals = ResidualNorms(points, best);
  // A floor on the scale: on exact data the median residual is rounding
  // noise, and a threshold of a few 1e-13 mm would reject good points.
  double extent_mm = 0;
  for (const auto& p : points) extent_mm = std::max(extent_mm, p.b1_p_mm.cwiseAbs().maxCoeff());
  const double min_scale_mm = std::max(tol::kMinRobustScale_mm, 1e-12 * extent_mm);
  // Byte masks, not vector<bool>: compared and copied whole every refit.
  std::vector<char> inlier(n, 1);
  std::vector<std::vector<char>> seen;
  RobustInfo info;
  StatusOr<Solution> fit_in = Status::Ok();
  for (int it = 0; it < tol::kRobustMaxIterations; ++it) {
    if (Status s = stop.Tick(n); !s.ok()) return s;
    // Scale from the median residual of the current fit, which the outliers
    // cannot move; residuals of a fit are smaller than the errors by
    // sqrt(1 - k / 3n). (A scale from the inliers' RSS was tried: it feeds
    // back -- each flagged point shrinks it -- and flags ~4% of good points.)
    const double median = KthSmallest(residuals, static_cast<size_t>(n / 2));
    const double scale =
        std::max(min_scale_mm, median / chi3_median * std::sqrt(3.0 * n / (3.0 * n - k_params)));
    const double threshold = chi3_cut * scale;
    std::vector<char> next(n);
    PointPairs kept;
    kept.reserve(points.size());
    for (int i = 0; i < n; ++i) {
      if (Status s = stop.Tick(); !s.ok()) return s;
      next[i] = residuals[i] <= threshold;
      if (next[i]) kept.push_back(points[i]);
    }
    if (!ValidateGeometryForFamily(kept, family).ok()) break;  // keep the last good set
    auto candidate = SolveOptimal(ProblemView{kept, problem.model, problem.options}, stop);
    if (stop.stopped()) return stop.status();
    if (!candidate.ok()) break;
    inlier = std::move(next);
    fit_in = std::move(candidate);
    info.scale_mm = scale;
    info.threshold_mm = threshold;
    info.iterations = it + 1;
    if (Status s = stop.Tick(n); !s.ok()) return s;
    residuals = ResidualNorms(points, Fit{fit_in->b1_R_b2, fit_in->b1_t_b2_mm});
    if (Status s = stop.Tick(n); !s.ok()) return s;
    // Stop at a fixed point, or when the sets start to cycle.
    if (std::find(seen.begin(), seen.end(), inlier) != seen.end()) break;
    seen.push_back(inlier);
  }
  if (!fit_in.ok() || info.iterations == 0) return SolveOptimal(problem, stop);

  Solution solution = std::move(fit_in).value();
  solution.estimator = EstimatorKind::kRobust;
  char quantile_pct[16];
  std::snprintf(quantile_pct, sizeof quantile_pct, "%g", 100 * tol::kOutlierQuantile);
  solution.summary.method = std::string("least-median start over minimal subsets") +
                            (m < n ? " (scored on " + std::to_string(m) + " sampled points)" : "") +
                            " + chi(3) " + quantile_pct + "% threshold on a median scale + " +
                            solution.summary.method + " on the inliers";
  ComputeResiduals(points, solution);  // for every input point, input order
  solution.rss_mm2 = 0;
  solution.max_residual_mm = 0;
  for (int i = 0; i < n; ++i) {
    if (!inlier[i]) {
      solution.outliers.push_back(i);
      continue;
    }
    solution.rss_mm2 += solution.residuals_mm[i] * solution.residuals_mm[i];
    solution.max_residual_mm = std::max(solution.max_residual_mm, solution.residuals_mm[i]);
  }
  solution.points_used = n - static_cast<int>(solution.outliers.size());
  solution.rms_mm = std::sqrt(solution.rss_mm2 / solution.points_used);
  SummariseOutliers(solution, info);
  solution.robust = info;
  if (Status s = stop.Poll(); !s.ok()) return s;
  return solution;
}

std::unique_ptr<Estimator> MakeRobustEstimator() { return std::make_unique<RobustEstimator>(); }

}  // namespace handclasp::internal
