// Large sets: above tol::kPointResidualsMaxPoints the Ceres refinements work
// on the three equivalent pairs of the moments instead of every point. They
// must still find the points' optimum: the pairs reproduce the points'
// centred RSS for every rotation, and the solutions are minima of the full
// objective over all points.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/estimator.h"
#include "core/family_fit.h"
#include "core/rotation.h"
#include "core/tolerances.h"
#include "test_util.h"

namespace handclasp {
namespace {

using testing::RandomRotation;

PointPairs NoisyPoints(int n, const Eigen::Matrix3d& r, const Eigen::Vector3d& t,
                       std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  PointPairs points = testing::ExactPoints(rng, n, r, t);
  std::normal_distribution<double> noise(0, 0.4);
  for (auto& p : points) {
    for (int k = 0; k < 3; ++k) p.b1_p_mm[k] += noise(rng);
  }
  return points;
}

double Rss(const PointPairs& points, const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
  double rss = 0;
  for (const auto& p : points) rss += (p.b1_p_mm - r * p.b2_p_mm - t).squaredNorm();
  return rss;
}

// The best translation for a rotation: c1 - R c2.
Eigen::Vector3d BestT(const PointPairs& points, const Eigen::Matrix3d& r) {
  const PointMoments mo = ComputeMoments(points);
  return mo.b1_c_mm - r * mo.b2_c_mm;
}

TEST(LargeSets, EquivalentPairsReproduceTheCentredRss) {
  std::mt19937_64 rng(51);
  const PointPairs points = NoisyPoints(5000, RandomRotation(rng), {100, 200, 300}, 51);
  const PointMoments mo = ComputeMoments(points);
  const PointPairs pairs = EquivalentPairs(mo);
  ASSERT_EQ(pairs.size(), 3u);
  const double offset = EquivalentPairsOffset_mm2(mo);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Matrix3d r = RandomRotation(rng);
    double centred = 0;
    for (const auto& p : points) {
      centred += ((p.b1_p_mm - mo.b1_c_mm) - r * (p.b2_p_mm - mo.b2_c_mm)).squaredNorm();
    }
    double equivalent = 0;
    for (const auto& p : pairs) equivalent += (p.b1_p_mm - r * p.b2_p_mm).squaredNorm();
    EXPECT_NEAR(equivalent + offset, centred, 1e-9 * centred);
  }
}

// The 2-DOF fit of 3,000 points (the equivalent-pairs path): no small step of
// phi or psi lowers the RSS over all points.
TEST(LargeSets, TiltFamilyFitIsTheMinimumOverAllPoints) {
  const Model model = *ParseModel("floor:wall");
  const double truth[2] = {0.9, -2.1};
  const PointPairs points =
      NoisyPoints(3000, model.family.Rotation(truth), Eigen::Vector3d(1300, -100, 1400), 52);
  ASSERT_GT(static_cast<int>(points.size()), tol::kPointResidualsMaxPoints);
  const auto s = Solve(Problem{points, model}, EstimatorKind::kOptimal);
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_NE(s->summary.method.find("equivalent pairs"), std::string::npos) << s->summary.method;
  EXPECT_NEAR(s->summary.final_cost, 0.5 * s->rss_mm2, 1e-6 * s->rss_mm2);
  const double best = Rss(points, s->b1_R_b2, s->b1_t_b2_mm);
  EXPECT_NEAR(best, s->rss_mm2, 1e-9 * best);
  const Eigen::Vector3d angles = model.family.Angles(s->b1_R_b2);
  for (int axis = 0; axis < 2; ++axis) {
    for (const double step : {-1e-6, 1e-6}) {
      double a[2] = {angles[0], angles[1]};
      a[axis] += step;
      const Eigen::Matrix3d r = model.family.Rotation(a);
      EXPECT_GT(Rss(points, r, BestT(points, r)), best) << "axis " << axis << " step " << step;
    }
  }
}

// The tilt prior on 3,000 points: the SO(3) fit minimises the points' RSS over
// (s_r^2) plus the prior, over every small rotation step.
TEST(LargeSets, TiltPriorFitIsTheMinimumOverAllPoints) {
  const Model model = *ParseModel("floor:wall");
  // Robot 2 stands 0.2 deg off the declared 90 deg.
  const Eigen::Matrix3d r_true = Rz(0.9) * Ry(DegToRad(90.2)) * Rz(-2.1);
  const PointPairs points = NoisyPoints(3000, r_true, Eigen::Vector3d(1300, -100, 1400), 53);
  Problem problem{points, model};
  problem.options.sigma_mm = 0.3;
  problem.options.tilt_sigma_deg = 0.1;
  const auto s = Solve(problem, EstimatorKind::kOptimal);
  ASSERT_TRUE(s.ok()) << s.status().message();
  ASSERT_TRUE(s->tilt_prior);
  const double sigma_r = std::sqrt(2.0) * 0.3;
  const double sigma_tilt = DegToRad(0.1);
  const auto objective = [&](const Eigen::Matrix3d& r) {
    const Eigen::Vector3d z2 = r.col(2);
    const double tilt = std::atan2(std::hypot(z2.x(), z2.y()), z2.z());
    const double prior = (tilt - model.family.tilt_rad) / sigma_tilt;
    return Rss(points, r, BestT(points, r)) / (sigma_r * sigma_r) + prior * prior;
  };
  const double best = objective(s->b1_R_b2);
  EXPECT_LT((s->b1_t_b2_mm - BestT(points, s->b1_R_b2)).norm(), 1e-9);
  for (int axis = 0; axis < 3; ++axis) {
    for (const double step : {-1e-6, 1e-6}) {
      Eigen::Vector3d w = Eigen::Vector3d::Zero();
      w[axis] = step;
      EXPECT_GT(objective(MatrixFromRotationVector(w) * s->b1_R_b2), best)
          << "axis " << axis << " step " << step;
    }
  }
}

// The same fit either side of the threshold: 1,000 points through the point
// residuals, the same points plus one exact repeat of each through the pairs
// (which doubles M and the RSS and leaves the optimum where it was; with the
// tilt prior, an a-priori sigma sqrt(2) larger keeps the points' weight).
TEST(LargeSets, BothPathsAgree) {
  const Model model = *ParseModel("floor:wall");
  const double truth[2] = {-0.3, 1.2};
  const PointPairs points =
      NoisyPoints(tol::kPointResidualsMaxPoints, model.family.Rotation(truth), {900, 50, 700}, 54);
  PointPairs doubled = points;
  doubled.insert(doubled.end(), points.begin(), points.end());
  for (const bool prior : {false, true}) {
    Problem small{points, model}, large{doubled, model};
    if (prior) {
      small.options.sigma_mm = 0.3;
      large.options.sigma_mm = 0.3 * std::sqrt(2.0);
      small.options.tilt_sigma_deg = large.options.tilt_sigma_deg = 0.5;
    }
    const auto a = Solve(small, EstimatorKind::kOptimal);
    const auto b = Solve(large, EstimatorKind::kOptimal);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EIGEN_NEAR(a->b1_R_b2, b->b1_R_b2, 1e-10);
    EXPECT_EIGEN_NEAR(a->b1_t_b2_mm, b->b1_t_b2_mm, 1e-10);
  }
}

}  // namespace
}  // namespace handclasp
