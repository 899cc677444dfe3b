#include "server/compare.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "core/rotation.h"

namespace handclasp::server {
namespace {

// Brute force: a dense Fibonacci sphere, for reference.
double SampledMax(const Eigen::Matrix3d& A, const Eigen::Vector3d& d, double r, int n) {
  double best = d.norm();
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / n;
    const double rho = std::sqrt(1.0 - z * z);
    const Eigen::Vector3d p(rho * std::cos(golden * i), rho * std::sin(golden * i), z);
    best = std::max(best, (A * (r * p) + d).norm());
  }
  return best;
}

Eigen::Matrix3d RandomRotation(std::mt19937& rng, double max_angle_rad) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, max_angle_rad);
  const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  return Eigen::AngleAxisd(u(rng), axis).toRotationMatrix();
}

TEST(CompareTest, PureTranslation) {
  const Eigen::Matrix3d R = Rz(0.3);
  const auto md =
      MaxDisplacementOverBall(R, Eigen::Vector3d(1, 2, 2), R, Eigen::Vector3d::Zero(), 1000.0);
  EXPECT_NEAR(md.max_mm, 3.0, 1e-12);
}

TEST(CompareTest, PureRotationAboutZ) {
  // |(Rz(a) - I) p| is largest for p in the xy plane: 2 r sin(a / 2).
  const double a = 0.01;
  const auto md = MaxDisplacementOverBall(
      Rz(a), Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 2000.0);
  EXPECT_NEAR(md.max_mm, 2 * 2000.0 * std::sin(a / 2), 1e-9);
  EXPECT_NEAR(md.b2_p_mm.norm(), 2000.0, 1e-9);
  EXPECT_NEAR(md.b2_p_mm.z(), 0.0, 1e-6);
}

TEST(CompareTest, ZeroRadiusIsTheTranslationDifference) {
  const auto md = MaxDisplacementOverBall(
      Rz(1.0), Eigen::Vector3d(3, 0, 4), Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 0.0);
  EXPECT_DOUBLE_EQ(md.max_mm, 5.0);
}

TEST(CompareTest, MatchesDenseSamplingOnRandomPairs) {
  std::mt19937 rng(42);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int trial = 0; trial < 300; ++trial) {
    const double max_angle = trial % 2 == 0 ? 0.05 : kPi;
    const Eigen::Matrix3d a_R = RandomRotation(rng, kPi);
    const Eigen::Matrix3d b_R = a_R * RandomRotation(rng, max_angle);
    const double scale = trial % 3 == 0 ? 1e-3 : 10.0;
    const Eigen::Vector3d a_t(g(rng) * scale, g(rng) * scale, g(rng) * scale);
    const Eigen::Vector3d b_t = Eigen::Vector3d::Zero();
    const double r = 1500.0;
    const auto md = MaxDisplacementOverBall(a_R, a_t, b_R, b_t, r);
    const Eigen::Matrix3d A = a_R - b_R;
    const double sampled = SampledMax(A, a_t - b_t, r, 20000);
    // Exact >= any sample, and samples come close to it.
    ASSERT_GE(md.max_mm, sampled - 1e-9) << trial;
    ASSERT_LE(md.max_mm, sampled * (1 + 1e-3) + 1e-9) << trial;
    ASSERT_NEAR(md.b2_p_mm.norm(), r, 1e-6 * r) << trial;
    ASSERT_NEAR((A * md.b2_p_mm + a_t - b_t).norm(), md.max_mm, 1e-9) << trial;
  }
}

TEST(CompareTest, HardCaseTranslationAlongTheRotationAxis) {
  // d along the axis n: c = A^T d is orthogonal to the top eigenspace.
  const Eigen::Matrix3d a_R = Rz(0.02);
  const Eigen::Vector3d d(0, 0, 5);
  const auto md =
      MaxDisplacementOverBall(a_R, d, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 1000.0);
  const double rot = 2 * 1000.0 * std::sin(0.01);
  EXPECT_NEAR(md.max_mm, std::sqrt(rot * rot + 25.0), 1e-9);
}

}  // namespace
}  // namespace handclasp::server
