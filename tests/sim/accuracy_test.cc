// Statistical accuracy tests of the estimators on simulated handclasp sets.
//
// Every bound below is checked against statistics computed from fixed-seed
// simulations; nothing is a recorded result. The targets:
//   1. The paper's experiment (its three true poses, the 4-point tetrahedron,
//      3.7 mm tool-tip noise): `paper` median e_tran within 3..6 mm (the paper
//      reports a median of 4.5 mm over its 15 calibrations).
//   2. 12 random points: `optimal` median e_tran <= `paper`'s on the same sets
//      for every family, and at least 2x better than the paper's literal
//      procedure (`paper` on the first 4 of the 12); on nearly coplanar sets
//      for floor:wall, `optimal` at least 3x better than `paper`.
//   3. Exact data: both estimators recover the truth to 1e-6 mm.
//   4. Optimality, per trial: `optimal`'s residual sum of squares is never
//      above that of `paper`'s answer (which lies in the same family), nor,
//      for the 2-DOF family, above the best of a dense grid over (phi, psi);
//      both answers lie on the declared family.
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "tests/sim/simulation.h"

namespace handclasp::sim {
namespace {

constexpr EstimatorKind kPaper = EstimatorKind::kPaper;
constexpr EstimatorKind kOptimal = EstimatorKind::kOptimal;

// Target 1.
constexpr int kPaperExperimentTrials = 1000;
constexpr double kPaperMedianLow_mm = 3.0;
constexpr double kPaperMedianHigh_mm = 6.0;
// Target 2.
constexpr int kComparisonTrials = 500;
constexpr double kManyPointsGain = 2.0;  // paper (first 4) / optimal (12)
constexpr double kCoplanarGain = 3.0;    // paper / optimal, floor:wall
// Target 3.
constexpr int kExactTrials = 20;
constexpr double kExactTranslation_mm = 1e-6;
constexpr double kExactRotation_deg = 1e-6;

void Print(const std::string& scenario, const MethodErrors& e) {
  std::printf(
      "[ stats    ] %-42s %-16s median e_tran %7.3f mm  p95 %7.3f mm  "
      "median geodesic %7.4f deg  solved %d/%d  refused %d  errors %d\n",
      scenario.c_str(), e.method.c_str(), Median(e.e_tran_mm), Percentile(e.e_tran_mm, 95.0),
      Median(e.geodesic_deg), static_cast<int>(e.e_tran_mm.size()), e.trials, e.refused, e.errors);
  if (!e.first_refusal.empty()) {
    std::printf("[ stats    ]   first refusal: %s\n", e.first_refusal.c_str());
  }
}

// No status other than FAILED_PRECONDITION is acceptable from the core.
void ExpectNoErrors(const std::vector<MethodErrors>& runs) {
  for (const auto& run : runs) {
    EXPECT_EQ(run.errors, 0) << run.method << ": " << run.first_refusal;
  }
}

std::string FamilyTestName(Family family) {
  switch (family) {
    case Family::kFloorFloor:
      return "FloorFloor";
    case Family::kFloorCeiling:
      return "FloorCeiling";
    case Family::kFloorWall:
      return "FloorWall";
    case Family::kGeneral:
      return "General";
  }
  return "Unknown";
}

// ---------------------------------------------------------------------------
// 1. The paper's experiment.

class PaperExperiment : public ::testing::TestWithParam<Family> {};

TEST_P(PaperExperiment, PaperMedianTranslationErrorMatchesPublished) {
  const Family family = GetParam();
  Scenario scenario = StandardScenario(family, TetrahedronLayout(), 3.7);
  // The experiment's truth as measured, slightly off the nominal family.
  scenario.truth.mode = TruthMode::kPaperRaw;
  const auto runs =
      RunTrials(scenario, {EstimatorMethod(kPaper)}, kPaperExperimentTrials, /*seed=*/2014);
  ExpectNoErrors(runs);
  const MethodErrors& paper = runs[0];
  Print(scenario.name + " (paper truth)", paper);
  ASSERT_EQ(paper.refused, 0) << paper.first_refusal;
  ASSERT_EQ(static_cast<int>(paper.e_tran_mm.size()), kPaperExperimentTrials);
  const double median = Median(paper.e_tran_mm);
  EXPECT_GE(median, kPaperMedianLow_mm);
  EXPECT_LE(median, kPaperMedianHigh_mm);

  // The same on the nominal family, for the record: the off-family tilt of
  // the paper's truth (0.126 deg for floor:wall) is a small model error.
  scenario.truth.mode = TruthMode::kNominal;
  const auto nominal =
      RunTrials(scenario, {EstimatorMethod(kPaper)}, kPaperExperimentTrials, /*seed=*/2014);
  ExpectNoErrors(nominal);
  Print(scenario.name + " (nominal)", nominal[0]);
}

INSTANTIATE_TEST_SUITE_P(ThreeTruePoses, PaperExperiment,
                         ::testing::Values(Family::kFloorFloor, Family::kFloorCeiling,
                                           Family::kFloorWall),
                         [](const auto& test_info) { return FamilyTestName(test_info.param); });

// ---------------------------------------------------------------------------
// 2. Optimal against paper on 12 points.

class TwelveRandomPoints : public ::testing::TestWithParam<Family> {};

TEST_P(TwelveRandomPoints, OptimalBeatsPaperOnTheSameSets) {
  const Scenario scenario = StandardScenario(GetParam(), RandomBoxLayout(12), 3.7);
  const auto runs = RunTrials(scenario,
                              {EstimatorMethod(kOptimal), EstimatorMethod(kPaper),
                               EstimatorMethod(kPaper, /*first_points=*/4)},
                              kComparisonTrials, /*seed=*/12);
  ExpectNoErrors(runs);
  for (const auto& run : runs) Print(scenario.name, run);
  const MethodErrors& optimal = runs[0];
  const MethodErrors& paper = runs[1];
  const MethodErrors& paper4 = runs[2];
  // Random sets in a 1.2 x 1.2 x 0.7 m box are never degenerate.
  EXPECT_EQ(optimal.refused, 0) << optimal.first_refusal;
  EXPECT_EQ(paper.refused, 0) << paper.first_refusal;
  EXPECT_EQ(paper4.refused, 0) << paper4.first_refusal;
  ASSERT_FALSE(optimal.e_tran_mm.empty());
  ASSERT_FALSE(paper.e_tran_mm.empty());
  ASSERT_FALSE(paper4.e_tran_mm.empty());

  const double m_optimal = Median(optimal.e_tran_mm);
  const double m_paper = Median(paper.e_tran_mm);
  const double m_paper4 = Median(paper4.e_tran_mm);
  std::printf("[ stats    ] %-42s paper/optimal %.3f  paper(first 4)/optimal %.3f\n",
              scenario.name.c_str(), m_paper / m_optimal, m_paper4 / m_optimal);
  EXPECT_LE(m_optimal, m_paper);
  EXPECT_GE(m_paper4 / m_optimal, kManyPointsGain);
}

INSTANTIATE_TEST_SUITE_P(AllFamilies, TwelveRandomPoints,
                         ::testing::Values(Family::kFloorFloor, Family::kFloorCeiling,
                                           Family::kFloorWall, Family::kGeneral),
                         [](const auto& test_info) { return FamilyTestName(test_info.param); });

TEST(NearlyCoplanar, OptimalMuchBetterThanPaperForFloorWall) {
  const Scenario scenario = StandardScenario(
      Family::kFloorWall, NearlyCoplanarLayout(12, /*out_of_plane_std_mm=*/3.0), 3.7);
  const auto runs = RunTrials(scenario, {EstimatorMethod(kOptimal), EstimatorMethod(kPaper)},
                              kComparisonTrials, /*seed=*/33);
  ExpectNoErrors(runs);
  for (const auto& run : runs) Print(scenario.name, run);
  const MethodErrors& optimal = runs[0];
  const MethodErrors& paper = runs[1];
  // A refusal of a 3 mm-thick set would be legitimate for `paper` (its
  // 12-unknown fit needs non-coplanar points) but not expected at this
  // spread; it is counted and printed above. `optimal` needs no thickness.
  EXPECT_EQ(optimal.refused, 0) << optimal.first_refusal;
  ASSERT_GE(static_cast<int>(paper.e_tran_mm.size()), kComparisonTrials / 2)
      << "paper refused " << paper.refused << " sets: " << paper.first_refusal;
  ASSERT_FALSE(optimal.e_tran_mm.empty());
  const double ratio = Median(paper.e_tran_mm) / Median(optimal.e_tran_mm);
  std::printf("[ stats    ] %-42s paper/optimal %.3f\n", scenario.name.c_str(), ratio);
  EXPECT_GE(ratio, kCoplanarGain);
}

// ---------------------------------------------------------------------------
// 3. Exact data.

struct ExactCase {
  Family family;
  LayoutKind layout;
  TruthMode truth;
};

void PrintTo(const ExactCase& c, std::ostream* os) {
  *os << ModelName(c.family) << ", " << LayoutKindName(c.layout) << ", " << TruthModeName(c.truth);
}

class ExactData : public ::testing::TestWithParam<ExactCase> {};

TEST_P(ExactData, BothEstimatorsRecoverTheTruth) {
  const ExactCase c = GetParam();
  LayoutSpec layout = c.layout == LayoutKind::kTetrahedron ? TetrahedronLayout()
                      : c.layout == LayoutKind::kRandomBox ? RandomBoxLayout(12)
                                                           : NearlyCoplanarLayout(12);
  Scenario scenario = StandardScenario(c.family, layout, /*sigma_mm=*/0.0);
  scenario.truth.mode = c.truth;
  const auto runs = RunTrials(scenario, {EstimatorMethod(kPaper), EstimatorMethod(kOptimal)},
                              kExactTrials, /*seed=*/7);
  for (const auto& run : runs) {
    SCOPED_TRACE(scenario.name + " " + run.method);
    EXPECT_EQ(run.errors, 0) << run.first_refusal;
    EXPECT_EQ(run.refused, 0) << run.first_refusal;
    ASSERT_EQ(static_cast<int>(run.e_tran_mm.size()), kExactTrials);
    for (int i = 0; i < kExactTrials; ++i) {
      ASSERT_LE(run.e_tran_mm[i], kExactTranslation_mm) << "trial " << i;
      ASSERT_LE(run.geodesic_deg[i], kExactRotation_deg) << "trial " << i;
    }
  }
}

std::vector<ExactCase> AllExactCases() {
  std::vector<ExactCase> cases;
  for (Family family : AllFamilies()) {
    for (LayoutKind layout :
         {LayoutKind::kTetrahedron, LayoutKind::kRandomBox, LayoutKind::kNearlyCoplanar}) {
      for (TruthMode truth : {TruthMode::kNominal, TruthMode::kRandomAngles}) {
        cases.push_back({family, layout, truth});
      }
    }
  }
  return cases;
}

INSTANTIATE_TEST_SUITE_P(AllScenarios, ExactData, ::testing::ValuesIn(AllExactCases()),
                         [](const auto& test_info) {
                           const ExactCase& c = test_info.param;
                           std::string name = FamilyTestName(c.family);
                           name += c.layout == LayoutKind::kTetrahedron ? "Tetrahedron"
                                   : c.layout == LayoutKind::kRandomBox ? "RandomBox"
                                                                        : "NearlyCoplanar";
                           name += c.truth == TruthMode::kNominal ? "Nominal" : "RandomAngles";
                           return name;
                         });

// ---------------------------------------------------------------------------
// 4. Optimality.

constexpr int kOptimalityTrials = 100;
constexpr double kRelativeCost = 1e-9;  // relative slack on RSS comparisons
constexpr double kOnFamily = 1e-9;      // |R(2,2) - cos(tilt)|

double Rss(const PointPairs& points, const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
  double rss = 0;
  for (const auto& p : points) {
    rss += (p.b1_p_mm - r * p.b2_p_mm - t).squaredNorm();
  }
  return rss;
}

// min over a 1-degree grid of (phi, psi) of the RSS of Rz(phi) Ry(90) Rz(psi)
// with the best translation: RSS = S - 2 trace(R^T M) on centred points,
// M = sum q1 q2^T. An upper bound of the global minimum that a local
// minimum elsewhere would exceed.
double GridMinimumRssFloorWall(const PointPairs& points) {
  Eigen::Vector3d c1 = Eigen::Vector3d::Zero(), c2 = Eigen::Vector3d::Zero();
  for (const auto& p : points) {
    c1 += p.b1_p_mm;
    c2 += p.b2_p_mm;
  }
  c1 /= static_cast<double>(points.size());
  c2 /= static_cast<double>(points.size());
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  double s = 0;
  for (const auto& p : points) {
    const Eigen::Vector3d q1 = p.b1_p_mm - c1, q2 = p.b2_p_mm - c2;
    m += q1 * q2.transpose();
    s += q1.squaredNorm() + q2.squaredNorm();
  }
  std::vector<Eigen::Matrix3d> rz(360);
  for (int k = 0; k < 360; ++k) rz[k] = RotZ(k - 180.0);
  const Eigen::Matrix3d ry = RotY(90.0);
  double best = -1e300;
  for (int i = 0; i < 360; ++i) {
    const Eigen::Matrix3d a = rz[i] * ry;
    for (int j = 0; j < 360; ++j) {
      best = std::max(best, ((a * rz[j]).transpose() * m).trace());
    }
  }
  return s - 2.0 * best;
}

struct OptimalityCase {
  Family family;
  LayoutKind layout;
  double sigma_mm;
};

void PrintTo(const OptimalityCase& c, std::ostream* os) {
  *os << ModelName(c.family) << ", " << LayoutKindName(c.layout) << ", sigma " << c.sigma_mm
      << " mm";
}

class Optimality : public ::testing::TestWithParam<OptimalityCase> {};

TEST_P(Optimality, OptimalIsTheMinimumOverTheFamily) {
  const OptimalityCase c = GetParam();
  const LayoutSpec layout = c.layout == LayoutKind::kTetrahedron ? TetrahedronLayout()
                            : c.layout == LayoutKind::kRandomBox ? RandomBoxLayout(12)
                                                                 : NearlyCoplanarLayout(12);
  Scenario scenario = StandardScenario(c.family, layout, c.sigma_mm);
  scenario.truth.mode = TruthMode::kRandomAngles;
  int compared = 0;
  double worst_gain_over_grid = -1e300;
  const Status drawn =
      ForEachTrial(scenario, kOptimalityTrials, /*seed=*/44, [&](int i, const Trial& t) {
        SCOPED_TRACE(scenario.name + ", trial " + std::to_string(i));
        const auto optimal = Solve(t.problem, kOptimal);
        const auto paper = Solve(t.problem, kPaper);
        ASSERT_TRUE(optimal.ok()) << optimal.status().message();
        const PointPairs& pts = t.problem.points;
        const double rss_optimal = Rss(pts, optimal->b1_R_b2, optimal->b1_t_b2_mm);
        // The reported RSS is the RSS of the reported transform.
        ASSERT_NEAR(optimal->rss_mm2, rss_optimal, kRelativeCost * (1.0 + rss_optimal));
        for (const auto* sol : {&optimal, &paper}) {
          if (!sol->ok()) continue;
          const Eigen::Matrix3d& r = (*sol)->b1_R_b2;
          ASSERT_NEAR((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 0.0, kOnFamily);
          ASSERT_NEAR(r.determinant(), 1.0, kOnFamily);
          switch (c.family) {
            case Family::kFloorFloor:
              ASSERT_NEAR(r(2, 2), 1.0, kOnFamily);
              break;
            case Family::kFloorCeiling:
              ASSERT_NEAR(r(2, 2), -1.0, kOnFamily);
              break;
            case Family::kFloorWall:
              ASSERT_NEAR(r(2, 2), 0.0, kOnFamily);
              break;
            case Family::kGeneral:
              break;
          }
        }
        if (paper.ok()) {
          const double rss_paper = Rss(pts, paper->b1_R_b2, paper->b1_t_b2_mm);
          ASSERT_LE(rss_optimal, rss_paper + kRelativeCost * (1.0 + rss_paper));
          ++compared;
        }
        if (c.family == Family::kFloorWall) {
          const double grid = GridMinimumRssFloorWall(pts);
          ASSERT_LE(rss_optimal, grid + kRelativeCost * (1.0 + grid));
          worst_gain_over_grid = std::max(worst_gain_over_grid, (rss_optimal - grid) / grid);
        }
      });
  ASSERT_TRUE(drawn.ok()) << drawn.message();
  EXPECT_GE(compared, kOptimalityTrials / 2);
  if (c.family == Family::kFloorWall) {
    std::printf(
        "[ stats    ] %-42s sigma %4.1f: max (rss_optimal - rss_grid) / "
        "rss_grid = %.3g\n",
        scenario.name.c_str(), c.sigma_mm, worst_gain_over_grid);
  }
}

std::vector<OptimalityCase> AllOptimalityCases() {
  std::vector<OptimalityCase> cases;
  for (Family family : AllFamilies()) {
    for (LayoutKind layout :
         {LayoutKind::kTetrahedron, LayoutKind::kRandomBox, LayoutKind::kNearlyCoplanar}) {
      // The paper's noise, and a large one where local minima of the 2-DOF
      // family are more likely to matter.
      for (double sigma : {3.7, 50.0}) cases.push_back({family, layout, sigma});
    }
  }
  return cases;
}

INSTANTIATE_TEST_SUITE_P(AllScenarios, Optimality, ::testing::ValuesIn(AllOptimalityCases()),
                         [](const auto& test_info) {
                           const OptimalityCase& c = test_info.param;
                           std::string name = FamilyTestName(c.family);
                           name += c.layout == LayoutKind::kTetrahedron ? "Tetrahedron"
                                   : c.layout == LayoutKind::kRandomBox ? "RandomBox"
                                                                        : "NearlyCoplanar";
                           name += c.sigma_mm < 10 ? "PaperNoise" : "LargeNoise";
                           return name;
                         });

}  // namespace
}  // namespace handclasp::sim
