#include "core/estimator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/family_fit.h"
#include "core/rotation.h"
#include "core/tolerances.h"
#include "test_util.h"

namespace handclasp {
namespace {

using testing::ExactPoints;
using testing::RandomRotation;
using testing::Uniform;

// Exact data must come back to ~1e-9 (R entries, and t relative to the
// ~1.5 m coordinate scale).
constexpr double kExact = 1e-9;
constexpr int kRoundTrips = 1000;  // per family and estimator

// A rotation of `family` with random angles, with the edge cases mixed in:
// yaw near +-180 deg and exactly 180 (rotation by pi).
Eigen::Matrix3d RandomMember(const RotationFamily& family, std::mt19937_64& rng, int trial) {
  double angles[3];
  for (double& a : angles) a = Uniform(rng, -kPi, kPi);
  switch (trial % 5) {
    case 1:
      angles[0] = kPi - 1e-9;
      break;
    case 2:
      angles[0] = -kPi + 1e-9;
      break;
    case 3:
      angles[0] = kPi;
      if (family.kind == FamilyKind::kKnownTilt) angles[1] = kPi;
      break;
    default:
      break;
  }
  if (family.kind == FamilyKind::kFree) {
    if (trial % 5 == 3) return MatrixFromRotationVector(kPi * RandomRotation(rng).col(0));
    return RandomRotation(rng);
  }
  return family.Rotation(angles);
}

struct Case {
  const char* model;
  std::optional<double> tilt_deg;
};

class ExactRecovery : public ::testing::TestWithParam<std::tuple<Case, EstimatorKind>> {};

TEST_P(ExactRecovery, RecoversRandomTransforms) {
  const auto [c, kind] = GetParam();
  const Model model = *ParseModel(c.model, c.tilt_deg);
  std::mt19937_64 rng(1000 + static_cast<int>(kind));
  for (int trial = 0; trial < kRoundTrips; ++trial) {
    const Eigen::Matrix3d b1_R_b2 = RandomMember(model.family, rng, trial);
    const Eigen::Vector3d b1_t_b2_mm(Uniform(rng, -2000, 2000), Uniform(rng, -2000, 2000),
                                     Uniform(rng, -1500, 1500));
    const int n = 4 + trial % 9;
    const auto solution = Solve(Problem{ExactPoints(rng, n, b1_R_b2, b1_t_b2_mm), model}, kind);
    ASSERT_TRUE(solution.ok()) << solution.status().message();
    ASSERT_EIGEN_NEAR(solution->b1_R_b2, b1_R_b2, kExact) << c.model << " trial " << trial;
    ASSERT_EIGEN_NEAR(solution->b1_t_b2_mm, b1_t_b2_mm, kExact) << c.model << " trial " << trial;
    ASSERT_TRUE(IsRotation(solution->b1_R_b2));
    ASSERT_LT(solution->max_residual_mm, 1e-8);
    ASSERT_EQ(solution->points_used, n);
    ASSERT_EQ(static_cast<int>(solution->residuals_mm.size()), n);
    ASSERT_EQ(solution->free_parameters, model.family.free_parameters());
    ASSERT_EQ(solution->estimator, kind);
  }
}

INSTANTIATE_TEST_SUITE_P(
    EveryFamily, ExactRecovery,
    ::testing::Combine(::testing::Values(Case{"floor:floor", {}}, Case{"floor:ceiling", {}},
                                         Case{"floor:wall", {}}, Case{"general", {}},
                                         Case{"general", 0.0}, Case{"general", 180.0},
                                         Case{"general", 30.0}, Case{"general", 0.05},
                                         Case{"general", 179.95}),
                       ::testing::Values(EstimatorKind::kOptimal, EstimatorKind::kPaper)));

// RSS over the family by brute force, straight from the points.
double Rss(const PointPairs& points, const Eigen::Matrix3d& r) {
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (const auto& p : points) t += p.b1_p_mm - r * p.b2_p_mm;
  t /= static_cast<double>(points.size());
  double rss = 0;
  for (const auto& p : points) rss += (p.b1_p_mm - r * p.b2_p_mm - t).squaredNorm();
  return rss;
}

// The 2-DOF family has local minima; `optimal` must find the global one.
TEST(Optimal, TiltFamilyIsNeverWorseThanADenseGridSearch) {
  std::mt19937_64 rng(77);
  std::normal_distribution<double> noise(0.0, 1.0);
  constexpr int kSets = 200;
  constexpr int kGrid = 360;  // 1 degree over both angles
  int strictly_better = 0;
  for (int set = 0; set < kSets; ++set) {
    const double tilt_deg = set % 2 == 0 ? 90.0 : Uniform(rng, 5, 175);
    const Model model = *ParseModel("general", tilt_deg);
    const Eigen::Matrix3d truth = RandomMember(model.family, rng, set);
    // Few, noisy, sometimes badly spread points make local minima likely.
    const double sigma_mm = set % 4 == 0 ? 200.0 : 5.0;
    PointPairs points = ExactPoints(rng, 3 + set % 5, truth, Eigen::Vector3d(100, -50, 30));
    for (auto& p : points) {
      p.b1_p_mm += sigma_mm * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    }
    const auto solution = Solve(Problem{points, model}, EstimatorKind::kOptimal);
    ASSERT_TRUE(solution.ok()) << solution.status().message();
    const double best_rss = Rss(points, solution->b1_R_b2);
    ASSERT_NEAR(best_rss, solution->rss_mm2, 1e-6 * (1 + best_rss));
    double grid_rss = INFINITY;
    for (int i = 0; i < kGrid; ++i) {
      for (int j = 0; j < kGrid; ++j) {
        const double angles[2] = {-kPi + 2 * kPi * i / kGrid, -kPi + 2 * kPi * j / kGrid};
        grid_rss = std::min(grid_rss, Rss(points, model.family.Rotation(angles)));
      }
    }
    ASSERT_LE(best_rss, grid_rss * (1 + 1e-12) + 1e-9) << "set " << set;
    if (best_rss < grid_rss * (1 - 1e-9)) ++strictly_better;
  }
  // The grid is coarse, so the continuous optimum should beat it almost always.
  EXPECT_GT(strictly_better, kSets * 9 / 10);
}

// eqs. 10-11: the floor/floor projection of a given preliminary matrix.
TEST(Paper, ClosedFormEq10And11) {
  Eigen::Matrix3d m;  // n o a columns, a noisy Rz(-44.5 deg)
  m << 0.7141, 0.7003, 0.0021, -0.7010, 0.7129, -0.0032, 0.0044, 0.0018, 0.9987;
  const double nx = m(0, 0), ny = m(1, 0), ox = m(0, 1), oy = m(1, 1);
  const double norm = std::hypot(nx + oy, ny - ox);
  Eigen::Matrix3d expected;
  expected << (nx + oy) / norm, -(ny - ox) / norm, 0, (ny - ox) / norm, (nx + oy) / norm, 0, 0, 0,
      1;
  const FamilyFit fit = BestRotationInFamily(ParseModel("floor:floor")->family, m);
  EXPECT_EIGEN_NEAR(fit.rotation, expected, 1e-15);
}

// eqs. 29-30 with the misprint fixed: the (2,2) entry is -alpha (eq. 25).
TEST(Paper, ClosedFormEq29And30) {
  Eigen::Matrix3d m;  // a noisy Rz(20 deg) * Rx(180)
  m << 0.9390, 0.3431, 0.0120, 0.3411, -0.9401, -0.0061, 0.0052, 0.0071, -0.9992;
  const double nx = m(0, 0), ny = m(1, 0), ox = m(0, 1), oy = m(1, 1);
  const double norm = std::hypot(nx - oy, ny + ox);
  const double alpha = (nx - oy) / norm, beta = (ny + ox) / norm;
  Eigen::Matrix3d expected;
  expected << alpha, beta, 0, beta, -alpha, 0, 0, 0, -1;
  const FamilyFit fit = BestRotationInFamily(ParseModel("floor:ceiling")->family, m);
  EXPECT_EIGEN_NEAR(fit.rotation, expected, 1e-15);
  EXPECT_NEAR(fit.rotation.determinant(), 1.0, 1e-15);
}

// The floor/ceiling result is always a proper rotation, whatever the input.
TEST(Paper, FloorCeilingResultIsAlwaysProper) {
  std::mt19937_64 rng(31);
  const RotationFamily family = ParseModel("floor:ceiling")->family;
  for (int i = 0; i < 5000; ++i) {
    Eigen::Matrix3d m;
    for (int k = 0; k < 9; ++k) m.data()[k] = Uniform(rng, -2, 2);
    const FamilyFit fit = BestRotationInFamily(family, m);
    ASSERT_TRUE(IsRotation(fit.rotation));
    ASSERT_NEAR(fit.rotation(2, 2), -1.0, 1e-15);
  }
}

// The tilt-family Frobenius projection (eq. 18/21) is the global optimum.
TEST(Paper, TiltProjectionBeatsDenseGrid) {
  std::mt19937_64 rng(41);
  const RotationFamily family = ParseModel("floor:wall")->family;
  for (int i = 0; i < 100; ++i) {
    Eigen::Matrix3d m;
    for (int k = 0; k < 9; ++k) m.data()[k] = Uniform(rng, -1, 1);
    const FamilyFit fit = BestRotationInFamily(family, m);
    double grid = INFINITY;
    for (int a = 0; a < 360; ++a)
      for (int b = 0; b < 360; ++b) {
        const double angles[2] = {-kPi + 2 * kPi * a / 360, -kPi + 2 * kPi * b / 360};
        grid = std::min(grid, (family.Rotation(angles) - m).squaredNorm());
      }
    ASSERT_LE((fit.rotation - m).squaredNorm(), grid + 1e-12);
  }
}

TEST(Estimator, ParseNamesAndInterface) {
  EXPECT_EQ(*ParseEstimatorKind("optimal"), EstimatorKind::kOptimal);
  EXPECT_EQ(*ParseEstimatorKind("paper"), EstimatorKind::kPaper);
  EXPECT_FALSE(ParseEstimatorKind("magic").ok());
  for (const auto kind : {EstimatorKind::kOptimal, EstimatorKind::kPaper}) {
    EXPECT_EQ(MakeEstimator(kind)->kind(), kind);
    EXPECT_EQ(*ParseEstimatorKind(EstimatorName(kind)), kind);
  }
}

// Found by fuzz_solve_request: tilt_sigma_deg 1e-20 outweighed the points by
// ~40 orders of magnitude and the prior fit failed (then INTERNAL).
TEST(Estimator, TiltSigmaHasAFloor) {
  std::mt19937_64 rng(6);
  const Eigen::Matrix3d r = Rz(0.3) * Ry(kPi / 2) * Rz(-1.1);
  PointPairs points = ExactPoints(rng, 8, r, Eigen::Vector3d(1300, -100, 1400));
  for (auto& p : points) p.b1_p_mm += Eigen::Vector3d(Uniform(rng, -1, 1), 0, Uniform(rng, -1, 1));
  Problem problem{points, *ParseModel("floor:wall")};
  for (const double below : {1e-20, 0.99 * tol::kMinTiltSigma_deg}) {
    problem.options.tilt_sigma_deg = below;
    EXPECT_FALSE(ValidateOptions(problem.options).ok()) << below;
    const auto s = Solve(problem, EstimatorKind::kOptimal);
    ASSERT_FALSE(s.ok()) << below;
    EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(s.status().message().find("1e-6"), std::string::npos) << s.status().message();
  }
  for (const double sigma_mm : {1e-6, 1000.0}) {
    problem.options.tilt_sigma_deg = tol::kMinTiltSigma_deg;
    problem.options.sigma_mm = sigma_mm;
    const auto s = Solve(problem, EstimatorKind::kOptimal);
    ASSERT_TRUE(s.ok()) << sigma_mm << " mm: " << s.status().message();
    EXPECT_TRUE(s->tilt_prior);
  }
}

// Found by fuzz_solve_request (an Eigen assertion in the fuzz build, a read
// past the singular values in Release): two points, as many as a 1-DOF family
// needs, far apart in z, so the rotation about z is poorly conditioned.
TEST(Estimator, TwoPointsGetTheirConditioningDiagnosed) {
  const Eigen::Matrix3d r = Rz(0.8);
  const Eigen::Vector3d t(200, -50, 10);
  PointPairs points(2);
  points[0].b2_p_mm = Eigen::Vector3d(1248.8, -327.9, 410.3);
  points[1].b2_p_mm = Eigen::Vector3d(1009.3, 340.1, 39500.9);
  for (auto& p : points) p.b1_p_mm = r * p.b2_p_mm + t;
  const auto s = Solve(Problem{points, *ParseModel("ceiling:ceiling")}, EstimatorKind::kOptimal);
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_GT(s->diagnostics.condition_number, tol::kPoorCondition);
  ASSERT_TRUE(s->diagnostics.weakest_direction.has_value());
  EXPECT_NE(s->diagnostics.weakest_direction->find("close to one line"), std::string::npos)
      << *s->diagnostics.weakest_direction;
}

TEST(Estimator, ResidualsAreInInputOrder) {
  std::mt19937_64 rng(5);
  const Eigen::Matrix3d r = Rz(0.3);
  PointPairs points = ExactPoints(rng, 6, r, Eigen::Vector3d(10, 20, 30));
  points[4].b1_p_mm.z() += 12.0;  // one bad point
  const auto s = Solve(Problem{points, *ParseModel("floor:floor")}, EstimatorKind::kOptimal);
  ASSERT_TRUE(s.ok());
  const auto worst = std::max_element(s->residuals_mm.begin(), s->residuals_mm.end());
  EXPECT_EQ(worst - s->residuals_mm.begin(), 4);
  EXPECT_DOUBLE_EQ(*worst, s->max_residual_mm);
  double rss = 0;
  for (double x : s->residuals_mm) rss += x * x;
  EXPECT_NEAR(rss, s->rss_mm2, 1e-9);
  EXPECT_NEAR(std::sqrt(rss / 6), s->rms_mm, 1e-12);
}

}  // namespace
}  // namespace handclasp
