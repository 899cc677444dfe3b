// How the robust fit reports its outliers: one warning each when there are
// few; for many, one summary against what chance alone leaves out at the
// 99.5% threshold, with the worst few, and the full list in
// Solution::outliers. Also the robust fit itself at sizes where its subsets
// are scored on a subsample.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "core/metrics.h"
#include "core/rotation.h"
#include "core/stats.h"
#include "core/tolerances.h"
#include "test_util.h"

namespace handclasp {
namespace {

const Eigen::Matrix3d kR = Rz(-0.8);
const Eigen::Vector3d kT(1800, 250, 40);

// n floor:floor points with Gaussian tool-tip noise, the first `bad` of them
// shifted by 40..80 mm (so the bad ones are known).
PointPairs Noisy(int n, int bad, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  PointPairs points = testing::ExactPoints(rng, n, kR, kT);
  std::normal_distribution<double> noise(0, 0.3);
  for (auto& p : points) {
    for (int k = 0; k < 3; ++k) {
      p.b1_p_mm[k] += noise(rng);
      p.b2_p_mm[k] += noise(rng);
    }
  }
  for (int i = 0; i < bad; ++i) {
    points[i].b1_p_mm += testing::Uniform(rng, 40, 80) * Eigen::Vector3d(0.6, -0.8, 0);
  }
  return points;
}

int CountContaining(const std::vector<std::string>& warnings, const std::string& text) {
  return static_cast<int>(std::count_if(warnings.begin(), warnings.end(), [&](const auto& w) {
    return w.find(text) != std::string::npos;
  }));
}

// The binomial quantile written out another way: the pmf by its recurrence
// P(k + 1) = P(k) (n - k) / (k + 1) p / (1 - p), in long double.
int ReferenceBinomialQuantile(double level, int n, double p) {
  long double log_pmf = n * std::log1p(-static_cast<long double>(p));
  long double cdf = 0;
  for (int k = 0; k <= n; ++k) {
    cdf += std::exp(log_pmf);
    if (cdf >= level) return k;
    log_pmf += std::log(static_cast<long double>(n - k) / (k + 1)) +
               std::log(static_cast<long double>(p) / (1 - p));
  }
  return n;
}

TEST(OutlierReport, BinomialQuantileAsReference) {
  for (const int n : {1, 12, 100, 1000, 10000, 100000}) {
    for (const double level : {0.5, 0.9, 0.99}) {
      EXPECT_EQ(stats::BinomialQuantile(level, n, 0.005),
                ReferenceBinomialQuantile(level, n, 0.005))
          << n << " " << level;
    }
  }
  EXPECT_NEAR(stats::BinomialCdf(2, 4, 0.5), 11.0 / 16.0, 1e-15);
}

// Few outliers: one warning each, as for the 12-point sets of a cell.
TEST(OutlierReport, FewOutliersGetOneWarningEach) {
  const PointPairs points = Noisy(12, 2, 41);
  const auto s = Solve(Problem{points, *ParseModel("floor:floor")}, EstimatorKind::kAuto);
  ASSERT_TRUE(s.ok()) << s.status().message();
  ASSERT_TRUE(s->robust.has_value());
  ASSERT_GE(s->outliers.size(), 2u);
  ASSERT_LE(s->outliers.size(), static_cast<size_t>(tol::kMaxOutlierWarnings));
  EXPECT_EQ(CountContaining(s->warnings, "left out as an outlier"),
            static_cast<int>(s->outliers.size()));
  for (int i : s->outliers) {
    EXPECT_EQ(CountContaining(s->warnings, "point " + std::to_string(i + 1) + " left out"), 1);
  }
  EXPECT_EQ(CountContaining(s->warnings, "chance alone"), 0);
}

// A clean set of 20,000 points: ~0.5% of them beyond the threshold by
// construction. One summary warning, not a hundred; it quotes the expected
// count and its 99% bound, and names the 5 worst; the full list stays.
TEST(OutlierReport, ManyOutliersGetOneSummary) {
  const int n = 20000;
  const PointPairs points = Noisy(n, 0, 42);
  const auto s = Solve(Problem{points, *ParseModel("floor:floor")}, EstimatorKind::kAuto);
  ASSERT_TRUE(s.ok()) << s.status().message();
  ASSERT_TRUE(s->robust.has_value());
  const RobustInfo& info = *s->robust;
  const int left_out = static_cast<int>(s->outliers.size());
  EXPECT_GT(left_out, tol::kMaxOutlierWarnings);
  EXPECT_DOUBLE_EQ(info.expected_by_chance, 0.005 * n);
  EXPECT_EQ(info.chance_upper_bound, ReferenceBinomialQuantile(0.99, n, 0.005));
  // Clean data: about as many as chance leaves out (100, binomial sd 10;
  // 4 sd either way).
  EXPECT_NEAR(left_out, 100, 40);

  EXPECT_EQ(CountContaining(s->warnings, "left out as an outlier"), 0);
  ASSERT_EQ(CountContaining(s->warnings, "chance alone"), 1);
  const std::string summary = *std::find_if(s->warnings.begin(), s->warnings.end(), [](auto& w) {
    return w.find("chance alone") != std::string::npos;
  });
  EXPECT_NE(summary.find(std::to_string(left_out) + " of 20000 points left out"), std::string::npos)
      << summary;
  EXPECT_NE(summary.find("about 100 of 20000"), std::string::npos) << summary;
  EXPECT_NE(summary.find("at most " + std::to_string(info.chance_upper_bound)), std::string::npos)
      << summary;
  EXPECT_NE(summary.find(left_out > info.chance_upper_bound ? "so some of them are really bad"
                                                            : "so they may well be good points"),
            std::string::npos)
      << summary;

  // The worst: the 5 largest residuals among the outliers, largest first.
  ASSERT_EQ(info.worst_outliers.size(), static_cast<size_t>(tol::kOutlierExamples));
  std::vector<double> outlier_residuals;
  for (int i : s->outliers) outlier_residuals.push_back(s->residuals_mm[i]);
  std::sort(outlier_residuals.rbegin(), outlier_residuals.rend());
  for (size_t k = 0; k < info.worst_outliers.size(); ++k) {
    const int i = info.worst_outliers[k];
    EXPECT_EQ(s->residuals_mm[i], outlier_residuals[k]);
    EXPECT_NE(summary.find("point " + std::to_string(i + 1) + " ("), std::string::npos) << summary;
  }
  // The full list: every point beyond the threshold, ascending.
  std::vector<int> beyond;
  for (int i = 0; i < n; ++i) {
    if (s->residuals_mm[i] > info.threshold_mm) beyond.push_back(i);
  }
  EXPECT_EQ(s->outliers, beyond);
  EXPECT_EQ(s->points_used, n - left_out);
}

// Gross errors on a large set: more outliers than chance explains, and the
// summary says so; the worst named are gross errors. The fit (its subsets
// scored on a 1,000-point subsample) flags every bad point, few good ones,
// and stays as close to the truth as the fit of the good points alone.
TEST(OutlierReport, GrossErrorsOnALargeSetAreBeyondChance) {
  const int n = 10000, bad = 300;
  const PointPairs points = Noisy(n, bad, 43);
  const Model model = *ParseModel("floor:floor");
  const auto s = Solve(Problem{points, model}, EstimatorKind::kRobust);
  ASSERT_TRUE(s.ok()) << s.status().message();
  const RobustInfo& info = *s->robust;
  int bad_flagged = 0, good_flagged = 0;
  for (int i : s->outliers) (i < bad ? bad_flagged : good_flagged) += 1;
  EXPECT_EQ(bad_flagged, bad);
  EXPECT_LE(good_flagged, info.chance_upper_bound);
  for (int i : info.worst_outliers) EXPECT_LT(i, bad);
  EXPECT_EQ(CountContaining(s->warnings, "so some of them are really bad"), 1);

  const PointPairs good(points.begin() + bad, points.end());
  const auto oracle = Solve(Problem{good, model}, EstimatorKind::kOptimal);
  ASSERT_TRUE(oracle.ok());
  EXPECT_LE(ETran_mm(s->b1_t_b2_mm, kT), 2 * ETran_mm(oracle->b1_t_b2_mm, kT) + 0.01);
  EXPECT_LE(GeodesicError_deg(s->b1_R_b2, kR), 2 * GeodesicError_deg(oracle->b1_R_b2, kR) + 1e-4);
}

}  // namespace
}  // namespace handclasp
