// Tests of the simulation itself: truths on their families, layout geometry,
// noise statistics, determinism and the statistics helpers.
#include "tests/sim/simulation.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "core/rotation.h"

namespace handclasp::sim {
namespace {

constexpr double kExact = 1e-12;  // matrix entries of exact constructions
constexpr double kCoordinate_mm = 1e-9;

// Tilt between the two base z axes, degrees.
double TiltDeg(const Eigen::Matrix3d& r) {
  return std::acos(std::clamp(r(2, 2), -1.0, 1.0)) * 180.0 / kPi;
}

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / kPi;
}

TEST(Rotations, ElementaryRotationsAreRightHanded) {
  EXPECT_TRUE(RotZ(90).col(0).isApprox(Eigen::Vector3d::UnitY(), kExact));
  EXPECT_TRUE(RotX(90).col(1).isApprox(Eigen::Vector3d::UnitZ(), kExact));
  EXPECT_TRUE(RotY(90).col(2).isApprox(Eigen::Vector3d::UnitX(), kExact));
  // eq. 31: R = Rz(phi) Ry(theta) Rz(psi).
  EXPECT_TRUE(RotZyz(10, 20, 30).isApprox(RotZ(10) * RotY(20) * RotZ(30)));
}

// The sim and core must agree on conventions; a mismatch is a core bug.
TEST(Rotations, AgreeWithCore) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> angle(-180.0, 180.0);
  for (int i = 0; i < 100; ++i) {
    const double a = angle(rng), b = angle(rng), c = angle(rng);
    ASSERT_LE((RotX(a) - Rx(DegToRad(a))).norm(), kExact);
    ASSERT_LE((RotY(a) - Ry(DegToRad(a))).norm(), kExact);
    ASSERT_LE((RotZ(a) - Rz(DegToRad(a))).norm(), kExact);
    const EulerZyz e{DegToRad(a), DegToRad(b), DegToRad(c)};
    ASSERT_LE((RotZyz(a, b, c) - MatrixFromEulerZyz(e)).norm(), kExact);
  }
}

TEST(Truths, NominalTruthsLieOnTheirFamilies) {
  const Pose ff = NominalTruth(Family::kFloorFloor);
  EXPECT_NEAR(ff.b1_R_b2(2, 2), 1.0, kExact);
  EXPECT_NEAR(NearestAboutZAngleDeg(ff.b1_R_b2, Eigen::Matrix3d::Identity()), -44.501, 1e-6);

  const Pose fc = NominalTruth(Family::kFloorCeiling);
  const Eigen::Matrix3d fc_about_z = fc.b1_R_b2 * RotX(180).transpose();
  EXPECT_NEAR(fc_about_z(2, 2), 1.0, kExact);
  EXPECT_NEAR(TiltDeg(fc.b1_R_b2), 180.0, 1e-6);

  const Pose fw = NominalTruth(Family::kFloorWall);
  EXPECT_NEAR(fw.b1_R_b2(2, 2), 0.0, kExact);

  // Each is the paper's truth moved by about its tilt error, no more.
  EXPECT_NEAR(AngleDeg(ff.b1_R_b2, PaperTruth(Family::kFloorFloor).b1_R_b2), 0.001, 2e-4);
  EXPECT_NEAR(AngleDeg(fc.b1_R_b2, PaperTruth(Family::kFloorCeiling).b1_R_b2), 0.001, 2e-4);
  EXPECT_NEAR(AngleDeg(fw.b1_R_b2, PaperTruth(Family::kFloorWall).b1_R_b2), 0.126, 1e-3);
  for (Family f : AllFamilies()) {
    EXPECT_EQ(NominalTruth(f).b1_t_b2_mm, PaperTruth(f).b1_t_b2_mm);
  }
}

TEST(Truths, RandomAnglesStayOnTheFamily) {
  for (Family family : AllFamilies()) {
    Scenario s = StandardScenario(family, TetrahedronLayout(), 0.0);
    s.truth.mode = TruthMode::kRandomAngles;
    std::vector<double> tilts;
    for (int i = 0; i < 50; ++i) {
      auto trial = DrawTrial(s, /*seed=*/3, i);
      ASSERT_TRUE(trial.ok()) << trial.status().message();
      const Eigen::Matrix3d& r = trial->truth.b1_R_b2;
      ASSERT_NEAR((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 0, kExact);
      ASSERT_NEAR(r.determinant(), 1.0, kExact);
      tilts.push_back(TiltDeg(r));
    }
    switch (family) {
      case Family::kFloorFloor:
        for (double t : tilts) ASSERT_NEAR(t, 0.0, 1e-5);
        break;
      case Family::kFloorCeiling:
        for (double t : tilts) ASSERT_NEAR(t, 180.0, 1e-5);
        break;
      case Family::kFloorWall:
        for (double t : tilts) ASSERT_NEAR(t, 90.0, 1e-9);
        break;
      case Family::kGeneral:
        // Uniform on SO(3): the tilt's cosine is uniform on [-1, 1].
        EXPECT_GT(Percentile(tilts, 90), 120.0);
        EXPECT_LT(Percentile(tilts, 10), 60.0);
        break;
    }
  }
}

TEST(Layouts, TetrahedronHasOneMetreEdgesInTheWorkspace) {
  const Pose truth = NominalTruth(Family::kFloorWall);
  std::mt19937_64 rng(1);
  const auto p = MakeLayout(TetrahedronLayout(), WorkspaceCentre(truth), rng);
  ASSERT_EQ(p.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    for (int j = i + 1; j < 4; ++j) {
      EXPECT_NEAR((p[i] - p[j]).norm(), 1000.0, 1e-9);
    }
    EXPECT_GE(p[i].z(), 290.0);
    EXPECT_LE(p[i].z(), 1010.0);
  }
  // P4 off the plane of P1 P2 P3 by the tetrahedron's height, 816.5 mm.
  const Eigen::Vector3d n = (p[1] - p[0]).cross(p[2] - p[0]).normalized();
  EXPECT_NEAR(std::abs(n.dot(p[3] - p[0])), 1000.0 * std::sqrt(2.0 / 3.0), 1e-9);
}

TEST(Layouts, RandomBoxStaysInTheBox) {
  const Eigen::Vector3d centre(700, 200, 650);
  std::mt19937_64 rng(2);
  const LayoutSpec layout = RandomBoxLayout(2000);
  const auto p = MakeLayout(layout, centre, rng);
  ASSERT_EQ(p.size(), 2000u);
  Eigen::Vector3d lo = p[0], hi = p[0];
  for (const auto& q : p) {
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  for (int k = 0; k < 3; ++k) {
    EXPECT_GE(lo[k], centre[k] - layout.box_extent_mm[k] / 2);
    EXPECT_LE(hi[k], centre[k] + layout.box_extent_mm[k] / 2);
    EXPECT_GT(hi[k] - lo[k], 0.98 * layout.box_extent_mm[k]);
  }
}

TEST(Layouts, NearlyCoplanarHasTheRequestedThickness) {
  for (bool tilted : {false, true}) {
    std::mt19937_64 rng(4);
    const LayoutSpec layout = NearlyCoplanarLayout(2000, 3.0, tilted);
    const auto p = MakeLayout(layout, Eigen::Vector3d(0, 0, 650), rng);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& q : p) mean += q;
    mean /= static_cast<double>(p.size());
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    for (const auto& q : p) covariance += (q - mean) * (q - mean).transpose();
    covariance /= static_cast<double>(p.size());
    // Eigenvalues ascending: the plane normal first.
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(covariance);
    const Eigen::Vector3d rms = eigen.eigenvalues().cwiseSqrt();
    // Uniform on 1200 mm: RMS 1200 / sqrt(12) = 346 mm in-plane.
    EXPECT_NEAR(rms[2], 346.4, 20.0);
    EXPECT_NEAR(rms[1], 346.4, 20.0);
    EXPECT_NEAR(rms[0], 3.0, 0.2);
    if (!tilted) {
      EXPECT_NEAR(std::abs(eigen.eigenvectors()(2, 0)), 1.0, 1e-4);
    }
  }
}

TEST(Trials, ExactReadingsSatisfyTheTruth) {
  for (Family family : AllFamilies()) {
    const Scenario s = StandardScenario(family, RandomBoxLayout(12));
    auto trial = DrawTrial(s, /*seed=*/9, 0);
    ASSERT_TRUE(trial.ok());
    ASSERT_EQ(trial->exact.size(), 12u);
    ASSERT_EQ(trial->problem.points.size(), 12u);
    EXPECT_EQ(trial->problem.model.name, ModelName(family));
    for (const auto& pair : trial->exact) {
      const Eigen::Vector3d p1 = trial->truth.b1_R_b2 * pair.b2_p_mm + trial->truth.b1_t_b2_mm;
      ASSERT_LE((p1 - pair.b1_p_mm).norm(), kCoordinate_mm);
    }
  }
}

TEST(Trials, DeterministicPerSeedAndIndex) {
  const Scenario s = StandardScenario(Family::kGeneral, RandomBoxLayout(12));
  auto a = DrawTrial(s, 42, 7);
  auto b = DrawTrial(s, 42, 7);
  auto c = DrawTrial(s, 42, 8);
  auto d = DrawTrial(s, 43, 7);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok() && d.ok());
  for (int i = 0; i < 12; ++i) {
    EXPECT_EQ(a->problem.points[i].b1_p_mm, b->problem.points[i].b1_p_mm);
    EXPECT_EQ(a->problem.points[i].b2_p_mm, b->problem.points[i].b2_p_mm);
  }
  EXPECT_NE(a->problem.points[0].b1_p_mm, c->problem.points[0].b1_p_mm);
  EXPECT_NE(a->problem.points[0].b1_p_mm, d->problem.points[0].b1_p_mm);
}

TEST(Noise, GaussianErrorHasTheRequestedSigma) {
  const Scenario s = StandardScenario(Family::kFloorWall, RandomBoxLayout(12),
                                      /*sigma_mm=*/3.7);
  std::vector<double> e1, e2;
  ASSERT_TRUE(ForEachTrial(s, 500, 11, [&](int, const Trial& t) {
                for (std::size_t i = 0; i < t.exact.size(); ++i) {
                  for (int k = 0; k < 3; ++k) {
                    e1.push_back(t.problem.points[i].b1_p_mm[k] - t.exact[i].b1_p_mm[k]);
                    e2.push_back(t.problem.points[i].b2_p_mm[k] - t.exact[i].b2_p_mm[k]);
                  }
                }
              }).ok());
  for (const auto* e : {&e1, &e2}) {
    double ss = 0;
    for (double v : *e) ss += v * v;
    const double sigma = std::sqrt(ss / static_cast<double>(e->size()));
    // 18000 samples: the sample sigma is within 1.5% at ~3 standard errors.
    EXPECT_NEAR(sigma, 3.7, 0.055);
    EXPECT_NEAR(Mean(*e), 0.0, 0.1);
  }
}

TEST(Noise, GrossErrorsHitExactlyTheReportedRows) {
  Scenario s = StandardScenario(Family::kFloorFloor, RandomBoxLayout(12), 0.0);
  s.noise.gross_errors = 3;
  ASSERT_TRUE(ForEachTrial(s, 200, 13, [&](int, const Trial& t) {
                ASSERT_EQ(t.gross_error_rows.size(), 3u);
                for (int i = 0; i < 12; ++i) {
                  const double e = (t.problem.points[i].b1_p_mm - t.exact[i].b1_p_mm).norm() +
                                   (t.problem.points[i].b2_p_mm - t.exact[i].b2_p_mm).norm();
                  const bool gross = std::find(t.gross_error_rows.begin(), t.gross_error_rows.end(),
                                               i) != t.gross_error_rows.end();
                  if (gross) {
                    ASSERT_GE(e, 30.0 - 1e-9);
                    ASSERT_LE(e, 80.0 + 1e-9);
                  } else {
                    ASSERT_LE(e, kCoordinate_mm);
                  }
                }
              }).ok());
}

TEST(Statistics, PercentilesInterpolate) {
  const std::vector<double> v{4, 1, 3, 2};
  EXPECT_DOUBLE_EQ(Median(v), 2.5);
  EXPECT_DOUBLE_EQ(Percentile(v, 0), 1.0);
  EXPECT_DOUBLE_EQ(Percentile(v, 100), 4.0);
  EXPECT_DOUBLE_EQ(Percentile(v, 25), 1.75);
  EXPECT_DOUBLE_EQ(Median({5.0}), 5.0);
  EXPECT_DOUBLE_EQ(Median({1.0, 2.0, 10.0}), 2.0);
  EXPECT_TRUE(std::isnan(Median({})));
  EXPECT_DOUBLE_EQ(FractionAtMost(v, 2.0), 0.5);
  EXPECT_DOUBLE_EQ(Mean(v), 2.5);
}

}  // namespace
}  // namespace handclasp::sim
