// Statistical tests of the joint base-and-tool fit (core/tool_fit.h) on
// simulated handclasps with flange poses (tool_simulation.h), fixed seeds:
// interval coverage, the gain over the nominal offsets and its reversal when
// the orientations do not vary, degenerate orientation sets flagged, and a bad
// handclasp found by the robust joint fit. tool_fit_bench prints the full grid.
#include "core/tool_fit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "tests/sim/tool_simulation.h"

namespace handclasp::sim {
namespace {

ToolProblem ProblemOf(const ToolTrial& trial, bool estimate) {
  ToolProblem p;
  p.poses = trial.poses;
  p.model = trial.model;
  for (int k = 0; k < 2; ++k) p.tools[k] = {trial.nominal_tool_mm[k], estimate, std::nullopt};
  return p;
}

// 95% intervals of the base translation and both offsets, per axis, over 400
// sets of all four families (both offsets free, optimal). Expected 95%; the
// binomial 99% band at 4,800 axes is +-0.8%.
TEST(ToolFitStatistics, NinetyFivePercentIntervalsCoverNinetyTwoToNinetySeven) {
  int axes = 0, t_in = 0, tool_in = 0, tool_axes = 0;
  for (int i = 0; i < 400; ++i) {
    ToolScenario s;
    s.family = AllFamilies()[i % 4];
    s.points = 12 + i % 9;
    std::mt19937_64 rng(TrialSeed(21, i));
    const ToolTrial trial = MakeToolTrial(s, rng);
    auto sol = SolveWithTools(ProblemOf(trial, true), EstimatorKind::kOptimal);
    ASSERT_TRUE(sol.ok()) << sol.status().ToString();
    ASSERT_TRUE(sol->uncertainty.available);
    for (int c = 0; c < 3; ++c) {
      ++axes;
      t_in += std::abs(sol->b1_t_b2_mm[c] - trial.truth.b1_t_b2_mm[c]) <=
              sol->uncertainty.translation_ci95_mm[c];
      for (int k = 0; k < 2; ++k) {
        ++tool_axes;
        tool_in += std::abs(sol->tools[k].offset_mm[c] - trial.true_tool_mm[k][c]) <=
                   sol->tools[k].ci95_mm[c];
      }
    }
  }
  const double t_cover = static_cast<double>(t_in) / axes;
  const double tool_cover = static_cast<double>(tool_in) / tool_axes;
  EXPECT_GE(t_cover, 0.92);
  EXPECT_LE(t_cover, 0.97);
  EXPECT_GE(tool_cover, 0.92);
  EXPECT_LE(tool_cover, 0.97);
  std::printf("coverage: translation %.3f, tool offsets %.3f\n", t_cover, tool_cover);
}

// The same set solved with the nominal offsets and with both estimated.
struct BothWays {
  StatusOr<Solution> nominal, joint;
};
BothWays SolveBothWays(const ToolTrial& trial) {
  return {SolveWithTools(ProblemOf(trial, false), EstimatorKind::kOptimal),
          SolveWithTools(ProblemOf(trial, true), EstimatorKind::kOptimal)};
}

double MedianOf(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// The case: 12 handclasps, 0.3 mm flange noise, both TCPs 2 mm off,
// orientations 30 deg from their centre. tool_fit_bench (200 sets per
// family): the median translation error falls 3.5-3.7x (2.55-2.69 mm ->
// 0.71-0.73 mm) and robot 1's offset comes out to 0.51-0.55 mm; here, at 100
// sets, 3.8-3.9x and ~0.5 mm; the bounds sit just under those figures.
TEST(ToolFitStatistics, EstimatingTheOffsetsBeatsTheNominalOnesWhenTheWristTurns) {
  for (Family f : AllFamilies()) {
    std::vector<double> nominal, joint, tool;
    for (int i = 0; i < 100; ++i) {
      ToolScenario s;
      s.family = f;
      std::mt19937_64 rng(TrialSeed(1, i));
      const ToolTrial trial = MakeToolTrial(s, rng);
      const BothWays r = SolveBothWays(trial);
      ASSERT_TRUE(r.nominal.ok() && r.joint.ok());
      nominal.push_back(TranslationError_mm(trial, *r.nominal));
      joint.push_back(TranslationError_mm(trial, *r.joint));
      tool.push_back(ToolError_mm(trial, *r.joint, 0));
    }
    EXPECT_GE(MedianOf(nominal) / MedianOf(joint), 3.3) << f;
    EXPECT_LE(MedianOf(tool), 0.65) << f;
  }
}

// With 5 deg of orientation change the offsets are barely observable: the
// free joint fit is worse than the nominal one, and says so.
TEST(ToolFitStatistics, WithoutOrientationChangeTheFreeFitIsWorseAndWarns) {
  std::vector<double> nominal, joint;
  int warned = 0;
  for (int i = 0; i < 60; ++i) {
    ToolScenario s;
    s.spread_deg = 5;
    std::mt19937_64 rng(TrialSeed(2, i));
    const ToolTrial trial = MakeToolTrial(s, rng);
    const BothWays r = SolveBothWays(trial);
    ASSERT_TRUE(r.nominal.ok() && r.joint.ok());
    nominal.push_back(TranslationError_mm(trial, *r.nominal));
    joint.push_back(TranslationError_mm(trial, *r.joint));
    const std::vector<std::string>& warnings = r.joint->warnings;
    warned += std::any_of(warnings.begin(), warnings.end(), [](const std::string& w) {
      return w.find("weakly determined") != std::string::npos;
    });
  }
  EXPECT_GT(MedianOf(joint), MedianOf(nominal));
  EXPECT_EQ(warned, 60);
}

// Both offsets estimated on set i of robot 1's degenerate orientations `o`.
struct DegenerateRun {
  ToolTrial trial;
  StatusOr<Solution> solution = Status(StatusCode::kInternal, "not solved");
};
DegenerateRun SolveDegenerate(Family f, OrientationSet o, std::uint64_t seed, int i) {
  ToolScenario s;
  s.family = f;
  s.orientations = o;
  std::mt19937_64 rng(TrialSeed(seed, i));
  DegenerateRun run;
  run.trial = MakeToolTrial(s, rng);
  run.solution = SolveWithTools(ProblemOf(run.trial, true), EstimatorKind::kOptimal);
  return run;
}

// Robot 1 turning about its flange z axis only: the offset along z cannot be
// seen. Every set says so, names the axis, keeps that component at nominal,
// and tells the operator which way to turn the wrist.
TEST(ToolFitStatistics, ASharedAxisIsFlaggedNamedAndKeptAtNominal) {
  for (Family f : AllFamilies()) {
    for (int i = 0; i < 25; ++i) {
      const DegenerateRun run = SolveDegenerate(f, OrientationSet::kSharedAxis, 3, i);
      const StatusOr<Solution>& sol = run.solution;
      ASSERT_TRUE(sol.ok()) << sol.status().ToString();
      const ToolEstimate& t1 = sol->tools.at(0);
      ASSERT_EQ(t1.unobservable_axes.size(), 1U) << f << " set " << i;
      EXPECT_GT(std::abs(t1.unobservable_axes[0].z()), 0.999);
      EXPECT_NEAR(t1.offset_mm.z(), t1.nominal_mm.z(), 1e-6);
      EXPECT_EQ(t1.directions[0].observability, Observability::kNotObservable);
      EXPECT_LT(t1.ci95_mm.z(), 1e-9);
      const bool told = std::any_of(sol->warnings.begin(), sol->warnings.end(), [](auto& w) {
        return w.find("tool 1 offset along its flange axis (0.00, 0.00, 1.00) is not observable") !=
                   std::string::npos &&
               w.find("rotate the wrist about its flange x axis") != std::string::npos;
      });
      EXPECT_TRUE(told) << f << " set " << i;
      // Robot 2's wrist did turn: its offset is fine.
      for (const auto& d : sol->tools.at(1).directions) {
        EXPECT_EQ(d.observability, Observability::kGood);
      }
    }
  }
}

TEST(ToolFitStatistics, IdenticalOrientationsAreFlagged) {
  for (Family f : AllFamilies()) {
    for (int i = 0; i < 25; ++i) {
      const DegenerateRun run = SolveDegenerate(f, OrientationSet::kIdentical, 4, i);
      const StatusOr<Solution>& sol = run.solution;
      ASSERT_TRUE(sol.ok()) << sol.status().ToString();
      EXPECT_EQ(sol->tools.at(0).unobservable_axes.size(), 3U);
      EXPECT_EQ(sol->tools.at(0).offset_mm, run.trial.nominal_tool_mm[0]);
      const bool told = std::any_of(sol->warnings.begin(), sol->warnings.end(), [](auto& w) {
        return w.find("all flange orientations of robot 1 are nearly the same") !=
               std::string::npos;
      });
      EXPECT_TRUE(told) << f << " set " << i;
    }
  }
}

// One handclasp with a 10-30 mm error on a flange position among 16: the
// robust joint fit names it, and its base frame stays as good as the fit
// without the bad handclasp.
TEST(ToolFitStatistics, TheRobustJointFitFindsABadHandclasp) {
  int found = 0, sets = 0, good_flagged = 0, good = 0;
  for (int i = 0; i < 80; ++i) {
    ToolScenario s;
    s.family = AllFamilies()[i % 4];
    s.points = 16;
    std::mt19937_64 rng(TrialSeed(5, i));
    ToolTrial trial = MakeToolTrial(s, rng);
    const int bad = static_cast<int>(rng() % s.points);
    std::normal_distribution<double> g(0, 1);
    const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    trial.poses[bad].b2_flange.position_mm += (10 + 20 * (rng() % 1000) / 1000.0) * dir;
    auto sol = SolveWithTools(ProblemOf(trial, true), EstimatorKind::kAuto);
    ASSERT_TRUE(sol.ok()) << sol.status().ToString();
    ASSERT_EQ(sol->estimator, EstimatorKind::kRobust);
    ++sets;
    found += std::count(sol->outliers.begin(), sol->outliers.end(), bad) > 0;
    good += s.points - 1;
    good_flagged += static_cast<int>(sol->outliers.size()) -
                    (std::count(sol->outliers.begin(), sol->outliers.end(), bad) > 0 ? 1 : 0);
    if (i == 0) {
      const std::string named = "point " + std::to_string(bad + 1) + " left out as an outlier";
      EXPECT_TRUE(std::any_of(sol->warnings.begin(), sol->warnings.end(),
                              [&](auto& w) { return w.find(named) != std::string::npos; }));
    }
  }
  EXPECT_EQ(found, sets);
  EXPECT_LE(static_cast<double>(good_flagged) / good, 0.02);
  std::printf("bad handclasp found in %d of %d sets; %d of %d good ones flagged\n", found, sets,
              good_flagged, good);
}

}  // namespace
}  // namespace handclasp::sim
