#include "core/rotation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "test_util.h"

namespace handclasp {
namespace {

using testing::RandomRotation;
using testing::Uniform;

constexpr double kTight = 1e-12;
constexpr int kTrials = 2000;

TEST(Rotation, ElementaryRotationsAreRightHanded) {
  // Rz(90) takes x to y, Rx(90) takes y to z, Ry(90) takes z to x.
  EXPECT_EIGEN_NEAR(Rz(kPi / 2) * Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), kTight);
  EXPECT_EIGEN_NEAR(Rx(kPi / 2) * Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ(), kTight);
  EXPECT_EIGEN_NEAR(Ry(kPi / 2) * Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitX(), kTight);
}

TEST(Rotation, WrapAngleIntoHalfOpenInterval) {
  EXPECT_DOUBLE_EQ(WrapAngle(kPi), kPi);
  EXPECT_DOUBLE_EQ(WrapAngle(-kPi), kPi);
  EXPECT_NEAR(WrapAngle(3 * kPi + 0.5), -kPi + 0.5, kTight);
  EXPECT_NEAR(WrapAngle(-0.25), -0.25, kTight);
}

TEST(Rotation, Eq31MatchesPaperClosedForm) {
  const double phi = 0.3, theta = 1.1, psi = -2.0;
  const double cf = std::cos(phi), sf = std::sin(phi), ct = std::cos(theta), st = std::sin(theta),
               cs = std::cos(psi), ss = std::sin(psi);
  Eigen::Matrix3d expected;
  expected << cf * ct * cs - sf * ss, -cf * ct * ss - sf * cs, cf * st, sf * ct * cs + cf * ss,
      -sf * ct * ss + cf * cs, sf * st, -st * cs, st * ss, ct;
  EXPECT_EIGEN_NEAR(MatrixFromEulerZyz({phi, theta, psi}), expected, kTight);
}

TEST(Rotation, EulerZyzRoundTripRandom) {
  std::mt19937_64 rng(1);
  for (int i = 0; i < kTrials; ++i) {
    const Eigen::Matrix3d r = RandomRotation(rng);
    const EulerZyz e = EulerZyzFromMatrix(r);
    ASSERT_GE(e.theta_rad, 0.0);
    ASSERT_LE(e.theta_rad, kPi);
    ASSERT_EIGEN_NEAR(MatrixFromEulerZyz(e), r, kTight);
  }
}

TEST(Rotation, EulerZyzNearAndAtTheSingularities) {
  std::mt19937_64 rng(2);
  for (int i = 0; i < kTrials; ++i) {
    const double psi = Uniform(rng, -kPi, kPi);
    // Exactly singular: phi is set to 0 and psi carries the rotation about z.
    for (const double theta : {0.0, kPi}) {
      const Eigen::Matrix3d r = Rz(Uniform(rng, -kPi, kPi)) * Ry(theta) * Rz(psi);
      const EulerZyz e = EulerZyzFromMatrix(r);
      ASSERT_EQ(e.phi_rad, 0.0);
      ASSERT_EIGEN_NEAR(MatrixFromEulerZyz(e), r, kTight);
    }
    // theta stays in [0, pi] whatever sign rounding gives the near-zero a_x, a_y
    // (fuzz_pose found theta = -pi for a floor:ceiling rotation).
    const Eigen::Matrix3d floor_ceiling = Rz(psi) * Rx(kPi);
    ASSERT_EQ(EulerZyzFromMatrix(floor_ceiling).theta_rad, kPi) << "psi " << psi;
    ASSERT_GE(EulerZyzFromMatrix(Rz(psi) * Ry(-1e-300)).theta_rad, 0.0) << "psi " << psi;
    ASSERT_EIGEN_NEAR(MatrixFromEulerZyz(EulerZyzFromMatrix(floor_ceiling)), floor_ceiling, kTight);
    // Within 1e-8 of the singularity the decomposition still reproduces r.
    for (const double theta : {1e-8, kPi - 1e-8}) {
      const Eigen::Matrix3d r = Rz(Uniform(rng, -kPi, kPi)) * Ry(theta) * Rz(psi);
      ASSERT_EIGEN_NEAR(MatrixFromEulerZyz(EulerZyzFromMatrix(r)), r, 1e-10);
    }
  }
}

TEST(Rotation, QuaternionRoundTripAndSign) {
  std::mt19937_64 rng(3);
  for (int i = 0; i < kTrials; ++i) {
    const Eigen::Matrix3d r = RandomRotation(rng);
    const Eigen::Vector4d q = QuaternionWxyzFromMatrix(r);
    ASSERT_GE(q[0], 0.0);
    ASSERT_NEAR(q.norm(), 1.0, kTight);
    ASSERT_EIGEN_NEAR(MatrixFromQuaternionWxyz(q), r, kTight);
  }
  // w first: a rotation of 90 deg about z is (cos 45, 0, 0, sin 45).
  const Eigen::Vector4d q = QuaternionWxyzFromMatrix(Rz(kPi / 2));
  EXPECT_EIGEN_NEAR(q, Eigen::Vector4d(std::sqrt(0.5), 0, 0, std::sqrt(0.5)), kTight);
}

TEST(Rotation, GeodesicAngleAccurateAtZeroAndPi) {
  std::mt19937_64 rng(4);
  for (int i = 0; i < kTrials; ++i) {
    const Eigen::Matrix3d a = RandomRotation(rng);
    const Eigen::Vector3d axis = RandomRotation(rng).col(0);
    for (const double angle : {0.0, 1e-9, 1e-5, 0.7, kPi - 1e-7, kPi}) {
      const Eigen::Matrix3d b = a * MatrixFromRotationVector(angle * axis);
      ASSERT_NEAR(GeodesicAngle(a, b), angle, 1e-12) << angle;
    }
  }
}

TEST(Rotation, ProjectToSO3IsNearestProperRotation) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (int i = 0; i < kTrials; ++i) {
    const Eigen::Matrix3d r = RandomRotation(rng);
    ASSERT_EIGEN_NEAR(ProjectToSO3(r), r, kTight);  // idempotent on SO(3)
    Eigen::Matrix3d m = r;
    for (int k = 0; k < 9; ++k) m.data()[k] += noise(rng);
    const Eigen::Matrix3d p = ProjectToSO3(m);
    ASSERT_TRUE(IsRotation(p));
    // Nearer to m than nearby rotations.
    for (int k = 0; k < 5; ++k) {
      const Eigen::Matrix3d other =
          p * MatrixFromRotationVector(Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
      ASSERT_LE((p - m).norm(), (other - m).norm() + 1e-12);
    }
  }
  // A reflection is mapped to a proper rotation (the determinant fix).
  const Eigen::Matrix3d reflection = Eigen::Vector3d(1, 1, -1).asDiagonal();
  EXPECT_TRUE(IsRotation(ProjectToSO3(reflection)));
}

TEST(Rotation, IsRotationRejectsNonRotations) {
  EXPECT_TRUE(IsRotation(Rx(0.3) * Rz(2.0)));
  EXPECT_FALSE(IsRotation(2.0 * Eigen::Matrix3d::Identity()));
  EXPECT_FALSE(IsRotation(Eigen::Vector3d(1, 1, -1).asDiagonal().toDenseMatrix()));
  Eigen::Matrix3d nan = Eigen::Matrix3d::Identity();
  nan(1, 1) = std::nan("");
  EXPECT_FALSE(IsRotation(nan));
}

TEST(Rotation, RotationVectorRoundTripIncludingPi) {
  std::mt19937_64 rng(6);
  for (int i = 0; i < kTrials; ++i) {
    const Eigen::Matrix3d r = RandomRotation(rng);
    ASSERT_EIGEN_NEAR(MatrixFromRotationVector(RotationVectorFromMatrix(r)), r, 1e-11);
  }
  for (const Eigen::Matrix3d& r : {Rx(kPi), Ry(kPi), Rz(kPi)}) {
    EXPECT_EIGEN_NEAR(MatrixFromRotationVector(RotationVectorFromMatrix(r)), r, 1e-11);
  }
}

}  // namespace
}  // namespace handclasp
