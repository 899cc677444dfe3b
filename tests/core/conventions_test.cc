#include "core/conventions.h"

#include <gtest/gtest.h>

#include <random>

#include "core/rotation.h"
#include "core/tolerances.h"
#include "test_util.h"

namespace handclasp {
namespace {

using testing::RandomRotation;

constexpr double kTight = 1e-10;

TEST(Conventions, ParseAndNames) {
  for (const char* name : {"abb", "kuka", "fanuc", "yaskawa", "zyz"}) {
    auto c = ParseConvention(name);
    ASSERT_TRUE(c.ok()) << name;
    EXPECT_EQ(ConventionName(*c), name);
    EXPECT_EQ(static_cast<int>(ConventionValueNames(*c).size()), ConventionValueCount(*c));
  }
  auto bad = ParseConvention("staubli");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("staubli"), std::string::npos);
}

TEST(Conventions, RoundTripEveryConvention) {
  std::mt19937_64 rng(11);
  for (const Convention c : {Convention::kAbb, Convention::kKuka, Convention::kFanuc,
                             Convention::kYaskawa, Convention::kZyz}) {
    for (int i = 0; i < 2000; ++i) {
      Pose pose;
      pose.rotation = RandomRotation(rng);
      pose.position_mm = Eigen::Vector3d(testing::Uniform(rng, -2000, 2000), 10.0 * i, -3.5);
      const auto values = ControllerFromPose(c, pose);
      ASSERT_EQ(static_cast<int>(values.size()), ConventionValueCount(c));
      const auto back = PoseFromController(c, values);
      ASSERT_TRUE(back.ok()) << back.status().message();
      ASSERT_EIGEN_NEAR(back->rotation, pose.rotation, kTight);
      ASSERT_EIGEN_NEAR(back->position_mm, pose.position_mm, kTight);
    }
  }
}

TEST(Conventions, GimbalLockRoundTrips) {
  for (const Convention c : {Convention::kKuka, Convention::kFanuc, Convention::kYaskawa}) {
    for (const double b : {kPi / 2, -kPi / 2}) {
      Pose pose;
      pose.rotation = Rz(0.4) * Ry(b) * Rx(-1.1);
      const auto back = PoseFromController(c, ControllerFromPose(c, pose));
      ASSERT_TRUE(back.ok());
      EXPECT_EIGEN_NEAR(back->rotation, pose.rotation, kTight);
    }
  }
}

// Found by fuzz_pose: a rotation with rounding in every entry (from a
// quaternion, a solve) and B just off +-90 deg came back up to 3e-4 rad off,
// because A and C were each read from entries of size cos(B).
TEST(Conventions, NearGimbalLockRoundTripsThroughAQuaternion) {
  std::mt19937_64 rng(12);
  for (const Convention c : {Convention::kKuka, Convention::kFanuc, Convention::kYaskawa}) {
    for (const double off_deg : {1e-3, 1e-6, 1e-8, 1e-10}) {
      for (const double sign : {1.0, -1.0}) {
        for (int i = 0; i < 100; ++i) {
          const Eigen::Matrix3d exact = Rz(testing::Uniform(rng, -kPi, kPi)) *
                                        Ry(sign * DegToRad(90 - off_deg)) *
                                        Rx(testing::Uniform(rng, -kPi, kPi));
          Pose pose;
          pose.rotation = MatrixFromQuaternionWxyz(QuaternionWxyzFromMatrix(exact));
          const auto back = PoseFromController(c, ControllerFromPose(c, pose));
          ASSERT_TRUE(back.ok());
          ASSERT_LT(GeodesicAngle(back->rotation, pose.rotation), 1e-14)
              << ConventionName(c) << " " << off_deg << " deg off " << sign * 90;
        }
      }
    }
  }
}

// Hand-computed examples from each vendor's documented formula.
TEST(Conventions, HandComputedExamples) {
  // KUKA A=90: the tool x axis points along base y.
  auto kuka = PoseFromController(Convention::kKuka, {100, 200, 300, 90, 0, 0});
  ASSERT_TRUE(kuka.ok());
  EXPECT_EIGEN_NEAR(kuka->rotation * Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), kTight);
  // KUKA C=90 (about x): tool y -> base z.
  auto kuka_c = PoseFromController(Convention::kKuka, {0, 0, 0, 0, 0, 90});
  EXPECT_EIGEN_NEAR(kuka_c->rotation * Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ(), kTight);
  // KUKA order matters: A=90, B=90 -> Rz(90) Ry(90): tool z -> Rz(90) x = base y.
  auto kuka_ab = PoseFromController(Convention::kKuka, {0, 0, 0, 90, 90, 0});
  EXPECT_EIGEN_NEAR(kuka_ab->rotation * Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitY(), kTight);
  // FANUC W,P,R = 90,0,0 is a rotation about x (W is the x angle, listed first).
  auto fanuc = PoseFromController(Convention::kFanuc, {0, 0, 0, 90, 0, 0});
  EXPECT_EIGEN_NEAR(fanuc->rotation, Rx(kPi / 2), kTight);
  // FANUC W=90, R=90: R = Rz(90) Rx(90): tool y -> Rz(90) z = z.
  auto fanuc_wr = PoseFromController(Convention::kFanuc, {0, 0, 0, 90, 0, 90});
  EXPECT_EIGEN_NEAR(fanuc_wr->rotation, Rz(kPi / 2) * Rx(kPi / 2), kTight);
  // Yaskawa Rx,Ry,Rz with the same composition as FANUC.
  auto yaskawa = PoseFromController(Convention::kYaskawa, {0, 0, 0, 10, 20, 30});
  EXPECT_EIGEN_NEAR(yaskawa->rotation, Rz(DegToRad(30)) * Ry(DegToRad(20)) * Rx(DegToRad(10)),
                    kTight);
  // ABB q1 = w: (cos 45, 0, 0, sin 45) is Rz(90).
  auto abb = PoseFromController(Convention::kAbb, {0, 0, 0, std::sqrt(0.5), 0, 0, std::sqrt(0.5)});
  ASSERT_TRUE(abb.ok());
  EXPECT_EIGEN_NEAR(abb->rotation, Rz(kPi / 2), kTight);
  // The paper's ZYZ.
  auto zyz = PoseFromController(Convention::kZyz, {0, 0, 0, 180, 89.874, -179.997});
  EXPECT_EIGEN_NEAR(zyz->rotation, MatrixFromEulerZyz({kPi, DegToRad(89.874), DegToRad(-179.997)}),
                    kTight);
}

TEST(Conventions, ToolOffsetMovesThePoint) {
  // A 200 mm tool along the flange z axis, flange pointing down (Rx(180)).
  auto pose = PoseFromController(Convention::kKuka, {500, 0, 800, 0, 0, 180});
  ASSERT_TRUE(pose.ok());
  EXPECT_EIGEN_NEAR(TipPoint(*pose, Eigen::Vector3d(0, 0, 200)), Eigen::Vector3d(500, 0, 600),
                    kTight);
  EXPECT_EIGEN_NEAR(TipPoint(*pose, Eigen::Vector3d::Zero()), Eigen::Vector3d(500, 0, 800), kTight);
}

TEST(Conventions, RejectsBadValues) {
  auto count = PoseFromController(Convention::kAbb, {0, 0, 0, 1, 0, 0});
  ASSERT_FALSE(count.ok());
  EXPECT_NE(count.status().message().find("7 values"), std::string::npos);
  auto nan = PoseFromController(Convention::kKuka, {0, 0, std::nan(""), 0, 0, 0});
  ASSERT_FALSE(nan.ok());
  EXPECT_EQ(nan.status().kind(), ErrorKind::kNonFinite);
  EXPECT_NE(nan.status().message().find('Z'), std::string::npos);
  auto norm = PoseFromController(Convention::kAbb, {0, 0, 0, 0.5, 0, 0, 0});
  ASSERT_FALSE(norm.ok());
  EXPECT_EQ(norm.status().kind(), ErrorKind::kOutOfRange);
  // Found by fuzz_pose: 1e308 mm positions made the tool tip Inf.
  auto far = PoseFromController(Convention::kFanuc, {0, -1e308, 0, 0, 0, 0});
  ASSERT_FALSE(far.ok());
  EXPECT_EQ(far.status().kind(), ErrorKind::kOutOfRange);
  EXPECT_NE(far.status().message().find('Y'), std::string::npos) << far.status().message();
  EXPECT_TRUE(
      PoseFromController(Convention::kFanuc, {0, -tol::kMaxAbsCoordinate_mm, 0, 0, 0, 0}).ok());
}

}  // namespace
}  // namespace handclasp
