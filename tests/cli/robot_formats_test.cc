// The URDF roll-pitch-yaw and the shortest-number text of the robot-software
// exports (client/cli/robot_formats.h), against a matrix built here from
// the angles, over random rotations and the gimbal-lock poses.
#include "client/cli/robot_formats.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

namespace handclasp::cli {
namespace {

Eigen::Matrix3d Rpy(double roll, double pitch, double yaw) {
  const double cr = std::cos(roll), sr = std::sin(roll), cp = std::cos(pitch), sp = std::sin(pitch),
               cy = std::cos(yaw), sy = std::sin(yaw);
  Eigen::Matrix3d rx, ry, rz;
  rx << 1, 0, 0, 0, cr, -sr, 0, sr, cr;
  ry << cp, 0, sp, 0, 1, 0, -sp, 0, cp;
  rz << cy, -sy, 0, sy, cy, 0, 0, 0, 1;
  return rz * ry * rx;
}

TEST(RobotFormats, RpyRebuildsRandomRotations) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(-3.14159, 3.14159);
  std::uniform_real_distribution<double> half(-1.5707, 1.5707);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Matrix3d r = Rpy(angle(rng), half(rng), angle(rng));
    const Eigen::Vector3d rpy = UrdfRpyFromMatrix(r);
    EXPECT_LE(std::abs(rpy[1]), 1.5707963267948966 + 1e-15);
    EXPECT_LT((Rpy(rpy[0], rpy[1], rpy[2]) - r).cwiseAbs().maxCoeff(), 1e-12) << i;
  }
}

TEST(RobotFormats, RpyAtGimbalLock) {
  for (double pitch : {1.5707963267948966, -1.5707963267948966}) {
    for (double roll : {0.0, 0.3, -2.0, 3.0}) {
      for (double yaw : {0.0, 1.1, -0.4}) {
        const Eigen::Matrix3d r = Rpy(roll, pitch, yaw);
        const Eigen::Vector3d rpy = UrdfRpyFromMatrix(r);
        EXPECT_EQ(rpy[2], 0.0);
        EXPECT_LT((Rpy(rpy[0], rpy[1], rpy[2]) - r).cwiseAbs().maxCoeff(), 1e-12)
            << pitch << " " << roll << " " << yaw;
      }
    }
  }
}

TEST(RobotFormats, ShortestDoubleReadsBackExactly) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> value(-2000.0, 2000.0);
  for (int i = 0; i < 1000; ++i) {
    const double v = value(rng) / 1000.0;
    EXPECT_EQ(std::strtod(ShortestDouble(v).c_str(), nullptr), v);
  }
  EXPECT_EQ(ShortestDouble(1.5), "1.5");
  EXPECT_EQ(ShortestDouble(-0.0), "0");
}

TEST(RobotFormats, FrameNames) {
  EXPECT_TRUE(CheckFrameName("robot1_base", "--parent-frame").ok());
  EXPECT_TRUE(CheckFrameName("cell-3/r2.base", "--parent-frame").ok());
  for (const std::string& bad :
       std::vector<std::string>{"", "a b", "-x", "a\"b", "<x>", std::string(129, 'a')}) {
    const Status s = CheckFrameName(bad, "--child-frame");
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(s.message().find("--child-frame"), std::string::npos) << s.message();
  }
}

}  // namespace
}  // namespace handclasp::cli
