// Unit tests of the joint base-and-tool fit (core/tool_fit.h): the profile's
// moment algebra against a direct least-squares solve, exact recovery, the
// global search against a denser one, the base-only path, and validation.
// The statistics (coverage, gains, degenerate sets, outliers) are in
// tests/sim/tool_fit_test.cc.
#include "core/tool_fit.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/QR>
#include <random>

#include "core/rotation.h"
#include "core/tool_fit/joint.h"
#include "core/tool_fit/profile.h"
#include "tests/core/test_util.h"

namespace handclasp {
namespace {

using testing::RandomRotation;
using testing::Uniform;

struct Case {
  Eigen::Matrix3d b1_R_b2;
  Eigen::Vector3d b1_t_b2_mm;
  Eigen::Vector3d tool_mm[2];
  FlangePoseList poses;
};

Eigen::Matrix3d FamilyMember(const RotationFamily& family, std::mt19937_64& rng) {
  const double a[3] = {Uniform(rng, -kPi, kPi), Uniform(rng, -kPi, kPi), 0};
  return family.kind == FamilyKind::kFree ? RandomRotation(rng) : family.Rotation(a);
}

// n handclasps, flange orientations turned by spread_deg about random axes,
// Gaussian noise on the flange positions.
Case MakeCase(const RotationFamily& family, int n, double spread_deg, double noise_mm,
              std::mt19937_64& rng) {
  Case c;
  c.b1_R_b2 = FamilyMember(family, rng);
  c.b1_t_b2_mm =
      Eigen::Vector3d(Uniform(rng, 800, 2000), Uniform(rng, -500, 500), Uniform(rng, -300, 300));
  c.tool_mm[0] = Eigen::Vector3d(Uniform(rng, -20, 20), Uniform(rng, -20, 20), 180);
  c.tool_mm[1] = Eigen::Vector3d(Uniform(rng, -20, 20), Uniform(rng, -20, 20), 220);
  std::normal_distribution<double> noise(0, noise_mm);
  const auto turned = [&](const Eigen::Matrix3d& base) {
    const Eigen::Vector3d axis = RandomRotation(rng).col(0);
    return Eigen::Matrix3d(base * Eigen::AngleAxisd(DegToRad(spread_deg), axis));
  };
  const Eigen::Matrix3d down = Rx(kPi);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p1(Uniform(rng, 200, 1400), Uniform(rng, -600, 600),
                             Uniform(rng, 200, 1000));
    const Eigen::Vector3d p2 = c.b1_R_b2.transpose() * (p1 - c.b1_t_b2_mm);
    FlangePoses f;
    f.b1_flange.rotation = turned(down);
    f.b2_flange.rotation = turned(down * Rz(kPi / 2));
    f.b1_flange.position_mm = p1 - f.b1_flange.rotation * c.tool_mm[0];
    f.b2_flange.position_mm = p2 - f.b2_flange.rotation * c.tool_mm[1];
    for (int k = 0; k < 3; ++k) {
      f.b1_flange.position_mm[k] += noise(rng);
      f.b2_flange.position_mm[k] += noise(rng);
    }
    c.poses.push_back(f);
  }
  return c;
}

ToolProblem ProblemOf(const Case& c, const std::string& model, const Eigen::Vector3d& error_mm,
                      bool estimate1 = true, bool estimate2 = true) {
  ToolProblem p;
  p.poses = c.poses;
  p.model = *ParseModel(model);
  p.tools[0] = {c.tool_mm[0] + error_mm, estimate1, std::nullopt};
  p.tools[1] = {c.tool_mm[1] - error_mm, estimate2, std::nullopt};
  return p;
}

const char* const kModels[] = {"floor:floor", "floor:ceiling", "floor:wall", "tilted:30:floor",
                               "general"};

TEST(ToolFitProfile, MatchesADirectLeastSquaresSolve) {
  std::mt19937_64 rng(3);
  for (const char* name : kModels) {
    const Model model = *ParseModel(name);
    const Case c = MakeCase(model.family, 9, 25, 0.5, rng);
    const tool_fit::JointData data = tool_fit::MakeJointData(c.poses, c.tool_mm[0], c.tool_mm[1]);
    tool_fit::Unknowns unknowns;
    unknowns.estimate = {true, true};
    const tool_fit::Profile profile(data, {}, unknowns);
    for (int trial = 0; trial < 5; ++trial) {
      const Eigen::Matrix3d r = RandomRotation(rng);
      // Stack r_i = q1 + R1 d1 - R q2 - R R2 d2 - t over (t, d1, d2).
      Eigen::MatrixXd a(3 * data.size(), 9);
      Eigen::VectorXd b(3 * data.size());
      for (int i = 0; i < data.size(); ++i) {
        a.block<3, 3>(3 * i, 0) = -Eigen::Matrix3d::Identity();
        a.block<3, 3>(3 * i, 3) = data.r1[i];
        a.block<3, 3>(3 * i, 6) = -r * data.r2[i];
        b.segment<3>(3 * i) = -(data.q1_mm[i] - r * data.q2_mm[i]);
      }
      const Eigen::VectorXd x = a.colPivHouseholderQr().solve(b);
      const double direct = (a * x - b).squaredNorm();
      const tool_fit::ProfilePoint at = profile.Evaluate(r);
      EXPECT_NEAR(at.cost_mm2, direct, 1e-7 * std::max(1.0, direct)) << name;
      EXPECT_EIGEN_NEAR(at.b1_t_b2_mm, Eigen::Vector3d(x.head<3>()), 1e-7);
      EXPECT_EIGEN_NEAR(at.d_mm[0], Eigen::Vector3d(x.segment<3>(3)), 1e-7);
      EXPECT_EIGEN_NEAR(at.d_mm[1], Eigen::Vector3d(x.segment<3>(6)), 1e-7);
    }
  }
}

TEST(ToolFit, ExactDataRecoversTheBaseFrameAndBothOffsets) {
  std::mt19937_64 rng(5);
  for (const char* name : kModels) {
    const Model model = *ParseModel(name);
    for (int trial = 0; trial < 3; ++trial) {
      const Case c = MakeCase(model.family, 10, 30, 0.0, rng);
      const ToolProblem p = ProblemOf(c, name, Eigen::Vector3d(2.0, -1.5, 2.5));
      auto s = SolveWithTools(p, EstimatorKind::kOptimal);
      ASSERT_TRUE(s.ok()) << name << ": " << s.status().ToString();
      EXPECT_LT(RadToDeg(GeodesicAngle(s->b1_R_b2, c.b1_R_b2)), 1e-6) << name;
      EXPECT_EIGEN_NEAR(s->b1_t_b2_mm, c.b1_t_b2_mm, 1e-7);
      ASSERT_EQ(s->tools.size(), 2U);
      EXPECT_EIGEN_NEAR(s->tools[0].offset_mm, c.tool_mm[0], 1e-6);
      EXPECT_EIGEN_NEAR(s->tools[1].offset_mm, c.tool_mm[1], 1e-6);
      EXPECT_LT(s->max_residual_mm, 1e-6) << name;
      EXPECT_EQ(s->free_parameters, model.family.free_parameters() + 6);
    }
  }
}

// The global search's answer against a grid four times denser in every angle
// (16x the points for two angles, 64x for SO(3)) whose best 32 points are all
// polished: on small, noisy problems with large TCP errors, where local
// minima are likeliest, the search never ends higher.
TEST(ToolFit, GlobalSearchIsNeverBeatenByADenserSearch) {
  std::mt19937_64 rng(11);
  for (const char* name : kModels) {
    const Model model = *ParseModel(name);
    const RotationFamily& family = model.family;
    for (int trial = 0; trial < 4; ++trial) {
      const Case c = MakeCase(family, 6, 20, 2.0, rng);
      const tool_fit::JointData data =
          tool_fit::MakeJointData(c.poses, c.tool_mm[0] + Eigen::Vector3d(3, 3, -3),
                                  c.tool_mm[1] + Eigen::Vector3d(-3, 2, 3));
      tool_fit::Unknowns unknowns;
      unknowns.estimate = {true, true};
      StopPoller stop;
      auto fit = tool_fit::GlobalJointFit(data, {}, unknowns, family, nullptr, stop);
      ASSERT_TRUE(fit.ok());
      const tool_fit::Profile profile(data, {}, unknowns);
      std::vector<std::pair<double, Eigen::Matrix3d>> grid;
      const int g1 = 4 * 360, g2 = 4 * 72, g3 = 4 * 20;
      if (family.kind == FamilyKind::kAboutZ) {
        for (int i = 0; i < g1; ++i) {
          const double a[1] = {2 * kPi * i / g1};
          const Eigen::Matrix3d r = family.Rotation(a);
          grid.emplace_back(profile.Evaluate(r).cost_mm2, r);
        }
      } else if (family.kind == FamilyKind::kKnownTilt) {
        for (int i = 0; i < g2; ++i) {
          for (int j = 0; j < g2; ++j) {
            const double a[2] = {2 * kPi * i / g2, 2 * kPi * j / g2};
            const Eigen::Matrix3d r = family.Rotation(a);
            grid.emplace_back(profile.Evaluate(r).cost_mm2, r);
          }
        }
      } else {
        for (int i = 0; i < g3; ++i) {
          for (int j = 0; j < g3; ++j) {
            for (int k = 0; k < g3; ++k) {
              const Eigen::Vector3d w =
                  kPi * (Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5) * (2.0 / g3) -
                         Eigen::Vector3d::Ones());
              if (w.norm() > kPi) continue;
              const Eigen::Matrix3d r = MatrixFromRotationVector(w);
              grid.emplace_back(profile.Evaluate(r).cost_mm2, r);
            }
          }
        }
      }
      std::partial_sort(grid.begin(), grid.begin() + 32, grid.end(),
                        [](const auto& a, const auto& b) { return a.first < b.first; });
      double dense = INFINITY;
      for (int i = 0; i < 32; ++i) {
        dense =
            std::min(dense, tool_fit::PolishJointFit(profile, family, grid[i].second).at.cost_mm2);
      }
      EXPECT_LE(fit->at.cost_mm2, dense * (1 + 1e-9) + 1e-9)
          << name << " trial " << trial << ": the search missed the global minimum";
    }
  }
}

TEST(ToolFit, WithNoOffsetEstimatedItIsTheBaseOnlySolve) {
  std::mt19937_64 rng(7);
  const Case c = MakeCase(ParseModel("floor:wall")->family, 12, 30, 0.3, rng);
  const ToolProblem p = ProblemOf(c, "floor:wall", Eigen::Vector3d(1, 1, 1), false, false);
  for (EstimatorKind kind : {EstimatorKind::kOptimal, EstimatorKind::kRobust, EstimatorKind::kPaper,
                             EstimatorKind::kAuto}) {
    auto joint = SolveWithTools(p, kind);
    Problem base(TipPoints(p.poses, p.tools[0].nominal_mm, p.tools[1].nominal_mm), p.model);
    auto alone = Solve(base, kind);
    ASSERT_TRUE(joint.ok() && alone.ok());
    EXPECT_EQ(joint->b1_R_b2, alone->b1_R_b2);
    EXPECT_EQ(joint->b1_t_b2_mm, alone->b1_t_b2_mm);
    EXPECT_EQ(joint->residuals_mm, alone->residuals_mm);
    EXPECT_TRUE(joint->tools.empty());
  }
}

TEST(ToolFit, EstimatingOneOffsetLeavesTheOtherAtItsNominalValue) {
  std::mt19937_64 rng(9);
  const Case c = MakeCase(ParseModel("floor:floor")->family, 10, 30, 0.0, rng);
  ToolProblem p = ProblemOf(c, "floor:floor", Eigen::Vector3d::Zero(), false, true);
  p.tools[1].nominal_mm += Eigen::Vector3d(2, 0, -1);
  auto s = SolveWithTools(p, EstimatorKind::kOptimal);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_EQ(s->tools.size(), 1U);
  EXPECT_EQ(s->tools[0].robot, 2);
  EXPECT_EIGEN_NEAR(s->tools[0].offset_mm, c.tool_mm[1], 1e-6);
  EXPECT_EIGEN_NEAR(s->b1_t_b2_mm, c.b1_t_b2_mm, 1e-7);
}

TEST(ToolFit, RefusesWhatItCannotSolve) {
  std::mt19937_64 rng(13);
  const Case c = MakeCase(ParseModel("general")->family, 12, 30, 0.3, rng);
  ToolProblem p = ProblemOf(c, "general", Eigen::Vector3d::Zero());

  auto paper = SolveWithTools(p, EstimatorKind::kPaper);
  EXPECT_EQ(paper.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(paper.status().message().find("paper"), std::string::npos);

  ToolProblem few = p;
  few.poses.resize(4);  // SO(3) + 2 offsets: 12 unknowns, needs 5
  auto too_few = SolveWithTools(few, EstimatorKind::kOptimal);
  EXPECT_EQ(too_few.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(too_few.status().kind(), ErrorKind::kTooFewPoints);
  EXPECT_NE(too_few.status().message().find("at least 5"), std::string::npos)
      << too_few.status().message();

  ToolProblem tilt = p;
  tilt.model = *ParseModel("floor:wall");
  tilt.options.tilt_sigma_deg = 1.0;
  EXPECT_EQ(SolveWithTools(tilt, EstimatorKind::kOptimal).status().code(),
            StatusCode::kInvalidArgument);

  ToolProblem bad_rotation = p;
  bad_rotation.poses[3].b2_flange.rotation(0, 0) += 0.1;
  auto refused = SolveWithTools(bad_rotation, EstimatorKind::kOptimal);
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(refused.status().row(), 3);
  EXPECT_NE(refused.status().message().find("point 4: robot 2"), std::string::npos);

  ToolProblem prior = p;
  prior.tools[0].prior_sigma_mm = 0.0;
  EXPECT_EQ(SolveWithTools(prior, EstimatorKind::kOptimal).status().code(),
            StatusCode::kInvalidArgument);
  prior.tools[0].prior_sigma_mm = NAN;
  EXPECT_EQ(SolveWithTools(prior, EstimatorKind::kOptimal).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(ToolFit, AStopCheckStopsTheSearch) {
  std::mt19937_64 rng(17);
  const Case c = MakeCase(ParseModel("general")->family, 12, 30, 0.3, rng);
  ToolProblem p = ProblemOf(c, "general", Eigen::Vector3d::Zero());
  int polls = 0;
  p.stop = [&polls]() {
    return ++polls > 3 ? Status(StatusCode::kDeadlineExceeded, "deadline") : Status::Ok();
  };
  auto s = SolveWithTools(p, EstimatorKind::kRobust);
  EXPECT_EQ(s.status().code(), StatusCode::kDeadlineExceeded);
}

}  // namespace
}  // namespace handclasp
