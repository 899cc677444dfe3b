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
#include <cstdio>
#include <memory>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "core/estimators/estimators.h"
#include "core/family_fit.h"
#include "core/stats.h"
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

class RobustEstimator final : public Estimator {
 public:
  EstimatorKind kind() const override { return EstimatorKind::kRobust; }

  Status Validate(const Problem& problem) const override {
    return ValidateForFamily(problem.points, problem.model.family);
  }

  StatusOr<Solution> Solve(const Problem& problem) const override {
    if (Status s = Validate(problem); !s.ok()) return s;
    const PointPairs& points = problem.points;
    const RotationFamily& family = problem.model.family;
    const int n = static_cast<int>(points.size());
    const int k_min = MinimumPoints(family);
    const auto optimal = MakeOptimalEstimator();

    // Too little redundancy to tell an outlier from the rest: plain optimal.
    if (n - k_min < 2) {
      auto solution = optimal->Solve(problem);
      if (solution.ok()) solution->estimator = kind();
      return solution;
    }

    // 1. Least-median start over minimal subsets.
    const size_t h = static_cast<size_t>((n + k_min + 1) / 2) - 1;  // LMedS coverage
    Fit best{};
    double best_score = INFINITY;
    for (const auto& subset : MinimalSubsets(n, k_min)) {
      PointPairs sub;
      for (int i : subset) sub.push_back(points[i]);
      if (!ValidateForFamily(sub, family).ok()) continue;
      Fit fit;
      if (!FitSubset(sub, family, &fit)) continue;
      const double score = KthSmallest(ResidualNorms(points, fit), h);
      if (score < best_score) {
        best_score = score;
        best = fit;
      }
    }
    if (!std::isfinite(best_score)) return optimal->Solve(problem);

    // 2. Iterate: scale from the median residual, chi(3) threshold, ML refit
    //    of the inliers, until the inlier set stops changing.
    const double chi3_median = std::sqrt(stats::ChiSquareQuantile(0.5, 3.0));
    const double chi3_cut = std::sqrt(stats::ChiSquareQuantile(tol::kOutlierQuantile, 3.0));
    const double k_params = family.free_parameters();
    std::vector<double> residuals = ResidualNorms(points, best);
    // A floor on the scale: on exact data the median residual is rounding
    // noise, and a threshold of a few 1e-13 mm would reject good points.
    double extent_mm = 0;
    for (const auto& p : points) extent_mm = std::max(extent_mm, p.b1_p_mm.cwiseAbs().maxCoeff());
    const double min_scale_mm = std::max(tol::kMinRobustScale_mm, 1e-12 * extent_mm);
    std::vector<bool> inlier(n, true);
    std::vector<std::vector<bool>> seen;
    RobustInfo info;
    StatusOr<Solution> fit_in = Status::Ok();
    for (int it = 0; it < tol::kRobustMaxIterations; ++it) {
      // Scale from the median residual of the current fit, which the outliers
      // cannot move; residuals of a fit are smaller than the errors by
      // sqrt(1 - k / 3n). (A scale from the inliers' RSS was tried: it feeds
      // back -- each flagged point shrinks it -- and flags ~4% of good points.)
      const double median = KthSmallest(residuals, static_cast<size_t>(n / 2));
      const double scale =
          std::max(min_scale_mm, median / chi3_median * std::sqrt(3.0 * n / (3.0 * n - k_params)));
      const double threshold = chi3_cut * scale;
      std::vector<bool> next(n);
      PointPairs kept;
      for (int i = 0; i < n; ++i) {
        next[i] = residuals[i] <= threshold;
        if (next[i]) kept.push_back(points[i]);
      }
      if (!ValidateForFamily(kept, family).ok()) break;  // keep the last good set
      auto candidate = optimal->Solve(Problem{kept, problem.model, problem.options});
      if (!candidate.ok()) break;
      inlier = next;
      fit_in = std::move(candidate);
      info = RobustInfo{scale, threshold, it + 1};
      residuals = ResidualNorms(points, Fit{fit_in->b1_R_b2, fit_in->b1_t_b2_mm});
      // Stop at a fixed point, or when the sets start to cycle.
      if (std::find(seen.begin(), seen.end(), inlier) != seen.end()) break;
      seen.push_back(inlier);
    }
    if (!fit_in.ok() || info.iterations == 0) return optimal->Solve(problem);

    Solution solution = std::move(fit_in).value();
    solution.estimator = kind();
    char quantile_pct[16];
    std::snprintf(quantile_pct, sizeof quantile_pct, "%g", 100 * tol::kOutlierQuantile);
    solution.summary.method = std::string("least-median start over minimal subsets + chi(3) ") +
                              quantile_pct + "% threshold on a median scale + " +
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
    solution.robust = info;
    return solution;
  }
};

}  // namespace

std::unique_ptr<Estimator> MakeRobustEstimator() { return std::make_unique<RobustEstimator>(); }

}  // namespace handclasp::internal
