// Statistical tests of what a calibration reports beyond R and t: the robust
// estimator, the confidence intervals, the installation check, the tilt
// prior and the next-point advice.
//
// Every bound is checked against statistics computed here from fixed-seed
// simulations; nothing is a recorded result. The targets:
//   1. Robust, 12 random points, 3.7 mm, 2 gross errors of 30..80 mm: median
//      e_tran of `robust` <= 1.15x that of `optimal` on the same sets without
//      the gross errors (floor:floor, floor:ceiling, floor:wall); for
//      `general` <= 1.20x the clean `optimal` (there even the oracle, `optimal`
//      on the 10 true inliers, is ~1.13x, as 2 of 12 points are gone); for
//      all families <= 1.05x the oracle. >= 95% of the bad points flagged, <= 3% of the
//      good ones. On clean sets `robust` <= 1.05x `optimal`. `auto` picks
//      `robust` for 12 points.
//   2. Interval coverage of `optimal`, mixed families (the four and a custom
//      tilt of 30 deg), 6..20 points, noise 0.5..5 mm: the true translation
//      inside +-translation_ci95_mm on 92..97% of the axis samples, the true
//      geodesic error <= rotation_ci95_deg on 92..97% of the sets; the same
//      with an a-priori sigma, and with the smallest redundancy (general with
//      3 points, floor:floor with 2).
//   3. Installation check, 12 points, 3.7 mm: robot 2 tilted 3 deg off the
//      declared family -> inconsistent in >= 99% of sets, with a warning
//      about the tilt; truth on the family -> consistent in >= 95%.
//   4. Tilt prior (tilt_sigma_deg 0.2) against the hard constraint and the
//      free model, 12 points, 3.7 mm, truth 0.126..0.3 deg off the nominal
//      tilt; asserted only what the measurements show with a margin: the
//      prior's medians (e_tran, geodesic) within 1.10x the better of hard and
//      free, its e_tran below the free model's, and at 0.3 deg off below the
//      hard constraint's in both.
//   5. Next-point advice: 5 points in a corner quarter of the workspace box,
//      3 more either advised (Advise, workspace = the full box) or uniform in
//      the box: advised gives the lower mean e_tran and geodesic error.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <ostream>
#include <random>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "core/model.h"
#include "tests/sim/experiments.h"
#include "tests/sim/simulation.h"

namespace handclasp::sim {
namespace {

constexpr double kPaperSigma_mm = 3.7;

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

std::string Name(Family family) { return std::string(ModelName(family)); }

double Fraction(int count, int total) {
  return total > 0 ? static_cast<double>(count) / total : std::nan("");
}

void ExpectAllSolved(const MethodErrors& e) {
  EXPECT_EQ(e.errors, 0) << e.method << ": " << e.first_refusal;
  EXPECT_EQ(e.refused, 0) << e.method << ": " << e.first_refusal;
}

// ---------------------------------------------------------------------------
// 1. Robust estimator.

// The medians' ratios have a sampling spread of ~2% at 1000 sets (floor:wall,
// seeds 1..3 at 2000 sets: robust/clean optimal 1.112, 1.145, 1.138), and the
// 1.15 target sits just above the oracle's own ratio (~1.09..1.13): sets are
// cheap except for floor:wall (2-DOF family, 220 minimal subsets).
constexpr int kRobustTrials = 2000;
constexpr int kRobustTrialsFloorWall = 1000;
constexpr int kGrossErrors = 2;
constexpr double kRobustVsClean = 1.15;         // constrained families
constexpr double kRobustVsCleanGeneral = 1.20;  // general
constexpr double kRobustVsOracle = 1.05;        // all families
constexpr double kRobustOnCleanSets = 1.05;
constexpr double kMinBadFlagged = 0.95;
constexpr double kMaxGoodFlagged = 0.03;
constexpr int kAutoSolveTrials = 50;  // full Solve(kAuto) on the first sets

class RobustOutliers : public ::testing::TestWithParam<Family> {};

TEST_P(RobustOutliers, NearOptimalAndFlagsTheGrossErrors) {
  const Family family = GetParam();
  const int trials = family == Family::kFloorWall ? kRobustTrialsFloorWall : kRobustTrials;
  const OutlierRun r = RunOutlierExperiment(family, 12, kGrossErrors, trials, /*seed=*/101);
  for (const MethodErrors* e :
       {&r.robust, &r.optimal, &r.oracle, &r.clean_optimal, &r.clean_robust}) {
    ExpectAllSolved(*e);
  }
  EXPECT_EQ(r.noise_mismatches, 0);
  EXPECT_EQ(r.auto_not_robust, 0);

  const double m_rg = Median(r.robust.e_tran_mm);
  const double m_og = Median(r.optimal.e_tran_mm);
  const double m_or = Median(r.oracle.e_tran_mm);
  const double m_oc = Median(r.clean_optimal.e_tran_mm);
  const double m_rc = Median(r.clean_robust.e_tran_mm);
  const double bad_rate = r.bad_flagged_fraction();
  const double good_rate = r.good_flagged_fraction();
  std::printf(
      "[ stats    ] %-30s %d sets, median e_tran: robust %.3f, optimal %.3f "
      "(with 2 gross errors); oracle %.3f; clean optimal %.3f, clean robust "
      "%.3f mm\n"
      "[ stats    ] %-30s robust/clean optimal %.3f  robust/oracle %.3f  "
      "oracle/clean optimal %.3f  clean robust/optimal %.3f  flagged bad "
      "%.2f%%  flagged good %.2f%%\n",
      r.scenario.c_str(), trials, m_rg, m_og, m_or, m_oc, m_rc, r.scenario.c_str(), m_rg / m_oc,
      m_rg / m_or, m_or / m_oc, m_rc / m_oc, 100 * bad_rate, 100 * good_rate);
  EXPECT_LE(m_rg, kRobustVsOracle * m_or);
  if (family == Family::kGeneral) {
    EXPECT_LE(m_rg, kRobustVsCleanGeneral * m_oc);
  } else {
    EXPECT_LE(m_rg, kRobustVsClean * m_oc);
  }
  EXPECT_LE(m_rc, kRobustOnCleanSets * m_oc);
  EXPECT_GE(bad_rate, kMinBadFlagged);
  EXPECT_LE(good_rate, kMaxGoodFlagged);

  // `auto` is `robust` for 12 points: the same answer, not just the name.
  Scenario gross = StandardScenario(family, RandomBoxLayout(12), kPaperSigma_mm);
  gross.noise.gross_errors = kGrossErrors;
  for (int i = 0; i < kAutoSolveTrials; ++i) {
    auto t = DrawTrial(gross, /*seed=*/101, i);
    ASSERT_TRUE(t.ok());
    const auto au = Solve(t->problem, EstimatorKind::kAuto);
    const auto ro = Solve(t->problem, EstimatorKind::kRobust);
    ASSERT_TRUE(au.ok() && ro.ok());
    EXPECT_EQ(au->estimator, EstimatorKind::kRobust);
    EXPECT_EQ(au->outliers, ro->outliers);
    EXPECT_LE((au->b1_t_b2_mm - ro->b1_t_b2_mm).norm(), 1e-9);
  }
}

INSTANTIATE_TEST_SUITE_P(AllFamilies, RobustOutliers,
                         ::testing::Values(Family::kFloorFloor, Family::kFloorCeiling,
                                           Family::kFloorWall, Family::kGeneral),
                         [](const auto& test_info) { return FamilyTestName(test_info.param); });

// ---------------------------------------------------------------------------
// 2. Interval coverage.

constexpr double kCoverageLow = 0.92;
constexpr double kCoverageHigh = 0.97;
constexpr int kCoverageTrials = 5000;  // 1000 per family kind
constexpr int kSmallRedundancyTrials = 2000;

void PrintCoverage(const std::string& what, const Coverage& c) {
  std::printf(
      "[ stats    ] %-44s sets %4d (refused %d, no intervals %d)  translation "
      "%.2f%% of %d axes  rotation %.2f%%  median half-width %.2f mm, bound "
      "%.3f deg\n",
      what.c_str(), c.sets, c.refused, c.unavailable, 100 * c.translation(), c.axes,
      100 * c.rotation(), Median(c.t_half_width_mm), Median(c.r_bound_deg));
}

void ExpectCoverage(const Coverage& c) {
  EXPECT_EQ(c.errors, 0);
  EXPECT_EQ(c.unavailable, 0);
  EXPECT_GE(c.translation(), kCoverageLow);
  EXPECT_LE(c.translation(), kCoverageHigh);
  EXPECT_GE(c.rotation(), kCoverageLow);
  EXPECT_LE(c.rotation(), kCoverageHigh);
}

class IntervalCoverage : public ::testing::TestWithParam<bool> {};

// GetParam(): SolveOptions.sigma_mm = the true sigma instead of the residual
// scale.
TEST_P(IntervalCoverage, MixedFamiliesSizesAndNoise) {
  const bool apriori = GetParam();
  const MixedCoverage c = RunMixedCoverage(kCoverageTrials, apriori, apriori ? 202 : 201);
  const std::string source = apriori ? "a-priori sigma" : "residual scale";
  for (int k = 0; k < kMixedKinds; ++k) {
    PrintCoverage(MixedKindName(k) + ", " + source, c.per_kind[k]);
  }
  PrintCoverage("all, " + source, c.all);
  EXPECT_EQ(c.all.refused, 0);
  ExpectCoverage(c.all);
}

INSTANTIATE_TEST_SUITE_P(Scale, IntervalCoverage, ::testing::Bool(), [](const auto& test_info) {
  return test_info.param ? std::string("AprioriSigma") : std::string("Residuals");
});

struct SmallCase {
  Family family;
  int points;
};

void PrintTo(const SmallCase& c, std::ostream* os) {
  *os << ModelName(c.family) << ", " << c.points << " points";
}

class SmallRedundancy : public ::testing::TestWithParam<SmallCase> {};

TEST_P(SmallRedundancy, CoverageHoldsWithFewDegreesOfFreedom) {
  const SmallCase c = GetParam();
  const Coverage cov = RunSmallCoverage(c.family, c.points, kSmallRedundancyTrials, 203);
  const int k = c.family == Family::kGeneral ? 6 : 4;
  PrintCoverage(Name(c.family) + ", " + std::to_string(c.points) +
                    " points (3n - k = " + std::to_string(3 * c.points - k) + ")",
                cov);
  // Random minimal sets are rarely degenerate; a refusal is legitimate.
  EXPECT_GE(cov.sets, kSmallRedundancyTrials * 9 / 10);
  ExpectCoverage(cov);
}

INSTANTIATE_TEST_SUITE_P(MinimalSets, SmallRedundancy,
                         ::testing::Values(SmallCase{Family::kGeneral, 3},
                                           SmallCase{Family::kFloorFloor, 2}),
                         [](const auto& test_info) {
                           return FamilyTestName(test_info.param.family) +
                                  std::to_string(test_info.param.points);
                         });

// ---------------------------------------------------------------------------
// 3. Installation check.

constexpr int kInstallationTrials = 1000;
constexpr double kTiltError_deg = 3.0;
constexpr double kMinInconsistent = 0.99;
constexpr double kMinConsistent = 0.95;

class InstallationCheck : public ::testing::TestWithParam<Family> {};

TEST_P(InstallationCheck, FlagsAWrongTiltAndAcceptsTheRightOne) {
  const Family family = GetParam();
  auto model = ParseModel(Name(family));
  ASSERT_TRUE(model.ok());
  int wrong_flagged = 0, wrong_warned = 0, right_consistent = 0;
  std::vector<double> wrong_estimate;
  for (int i = 0; i < kInstallationTrials; ++i) {
    for (const bool tilted : {true, false}) {
      std::mt19937_64 rng(TrialSeed(tilted ? 301 : 302, i));
      const Pose truth = TiltedTruth(family, tilted ? kTiltError_deg : 0.0, rng);
      const auto b1 = MakeLayout(RandomBoxLayout(12), WorkspaceCentre(truth), rng);
      const Trial trial = MakeTrial(truth, *model, b1, GaussianNoise(kPaperSigma_mm), rng);
      const auto s = Solve(trial.problem, EstimatorKind::kOptimal);
      ASSERT_TRUE(s.ok()) << s.status().message();
      ASSERT_TRUE(s->diagnostics.installation_check.has_value());
      const auto& check = *s->diagnostics.installation_check;
      if (!tilted) {
        if (check.consistent) ++right_consistent;
        continue;
      }
      wrong_estimate.push_back(check.estimated_tilt_deg);
      if (check.consistent) continue;
      ++wrong_flagged;
      const bool warned =
          std::any_of(s->warnings.begin(), s->warnings.end(), [](const std::string& w) {
            return w.find("angle between the robots' z axes") != std::string::npos &&
                   w.find("installation") != std::string::npos;
          });
      if (warned) ++wrong_warned;
    }
  }
  const double flagged = Fraction(wrong_flagged, kInstallationTrials);
  const double warned = Fraction(wrong_warned, kInstallationTrials);
  const double consistent = Fraction(right_consistent, kInstallationTrials);
  std::printf(
      "[ stats    ] %-14s tilted %.0f deg: inconsistent %.2f%% (with tilt "
      "warning %.2f%%), median estimated tilt %.3f deg; on the family: "
      "consistent %.2f%%\n",
      Name(family).c_str(), kTiltError_deg, 100 * flagged, 100 * warned, Median(wrong_estimate),
      100 * consistent);
  EXPECT_GE(flagged, kMinInconsistent);
  EXPECT_GE(warned, kMinInconsistent);
  EXPECT_GE(consistent, kMinConsistent);
}

INSTANTIATE_TEST_SUITE_P(ConstrainedFamilies, InstallationCheck,
                         ::testing::Values(Family::kFloorFloor, Family::kFloorCeiling,
                                           Family::kFloorWall),
                         [](const auto& test_info) { return FamilyTestName(test_info.param); });

// ---------------------------------------------------------------------------
// 4. Tilt prior.

constexpr int kTiltPriorTrials = 1000;
constexpr double kPriorSigma_deg = 0.2;
constexpr double kPriorNearBest = 1.10;

class TiltPrior : public ::testing::TestWithParam<TiltCase> {};

TEST_P(TiltPrior, NeverMuchWorseThanTheBetterOfHardAndFree) {
  const TiltCase c = GetParam();
  const TiltRuns runs = RunTiltCase(c, kPriorSigma_deg, kTiltPriorTrials, /*seed=*/401);
  for (const MethodErrors* e : {&runs.hard, &runs.prior, &runs.free}) {
    ExpectAllSolved(*e);
    std::printf(
        "[ stats    ] %-14s tilt %.3f deg off  %-16s median e_tran %.3f mm  "
        "mean %.3f mm  median geodesic %.4f deg  mean %.4f deg\n",
        Name(c.family).c_str(), c.off_deg, e->method.c_str(), Median(e->e_tran_mm),
        Mean(e->e_tran_mm), Median(e->geodesic_deg), Mean(e->geodesic_deg));
  }
  const double t_hard = Median(runs.hard.e_tran_mm);
  const double t_prior = Median(runs.prior.e_tran_mm);
  const double t_free = Median(runs.free.e_tran_mm);
  const double g_hard = Median(runs.hard.geodesic_deg);
  const double g_prior = Median(runs.prior.geodesic_deg);
  const double g_free = Median(runs.free.geodesic_deg);
  // The prior is a compromise: never far from the better of the two.
  EXPECT_LE(t_prior, kPriorNearBest * std::min(t_hard, t_free));
  EXPECT_LE(g_prior, kPriorNearBest * std::min(g_hard, g_free));
  // It keeps most of the constraint's gain over the free model.
  EXPECT_LT(t_prior, t_free);
  // At 0.3 deg off, the hard constraint's bias dominates its error.
  if (c.off_deg >= 0.3) {
    EXPECT_LT(g_prior, g_hard);
    EXPECT_LT(t_prior, t_hard);
  }
}

INSTANTIATE_TEST_SUITE_P(
    OffNominal, TiltPrior,
    ::testing::Values(TiltCase{Family::kFloorWall, 0.126}, TiltCase{Family::kFloorWall, 0.3},
                      TiltCase{Family::kFloorFloor, 0.2}, TiltCase{Family::kFloorFloor, 0.3}),
    [](const auto& test_info) {
      return FamilyTestName(test_info.param.family) + "Off" +
             std::to_string(static_cast<int>(std::lround(1000 * test_info.param.off_deg))) + "mdeg";
    });

// ---------------------------------------------------------------------------
// 5. Next-point advice.

constexpr int kAdviceTrials = 300;
constexpr int kStartPoints = 5;
constexpr int kAddedPoints = 3;

class NextPointAdvice : public ::testing::TestWithParam<Family> {};

TEST_P(NextPointAdvice, AdvisedPointsBeatRandomOnes) {
  const Family family = GetParam();
  const AdviceRuns r =
      RunAdviceExperiment(family, kStartPoints, kAddedPoints, kAdviceTrials, /*seed=*/501);
  std::printf(
      "[ stats    ] %-12s 5 corner + 3: e_tran mean advised %.3f random %.3f "
      "(ratio %.3f), median %.3f / %.3f; geodesic mean advised %.4f random "
      "%.4f (ratio %.3f), median %.4f / %.4f; failed %d\n",
      Name(family).c_str(), Mean(r.advised_e_tran_mm), Mean(r.random_e_tran_mm),
      Mean(r.advised_e_tran_mm) / Mean(r.random_e_tran_mm), Median(r.advised_e_tran_mm),
      Median(r.random_e_tran_mm), Mean(r.advised_geodesic_deg), Mean(r.random_geodesic_deg),
      Mean(r.advised_geodesic_deg) / Mean(r.random_geodesic_deg), Median(r.advised_geodesic_deg),
      Median(r.random_geodesic_deg), r.failed);
  EXPECT_EQ(r.failed, 0) << r.first_failure;
  ASSERT_EQ(static_cast<int>(r.advised_e_tran_mm.size()), kAdviceTrials);
  ASSERT_EQ(static_cast<int>(r.random_e_tran_mm.size()), kAdviceTrials);
  EXPECT_LT(Mean(r.advised_e_tran_mm), Mean(r.random_e_tran_mm));
  EXPECT_LT(Mean(r.advised_geodesic_deg), Mean(r.random_geodesic_deg));
}

INSTANTIATE_TEST_SUITE_P(Families, NextPointAdvice,
                         ::testing::Values(Family::kFloorFloor, Family::kFloorWall,
                                           Family::kGeneral),
                         [](const auto& test_info) { return FamilyTestName(test_info.param); });

}  // namespace
}  // namespace handclasp::sim
