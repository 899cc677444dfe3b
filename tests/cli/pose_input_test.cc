// In-process tests of the controller-pose input of `handclasp point add` /
// `point import` (client/cli/pose_input.h): flags and CSV pose columns.
#include "client/cli/pose_input.h"

#include <gtest/gtest.h>

#include <string>

#include "core/conventions.h"

namespace handclasp::cli {
namespace {

const Eigen::Vector3d kNoTool[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};

TEST(PoseInput, FlagsGiveTheTipPoint) {
  RobotPoseFlags flags{"100, 200, 300, 90, 0, 0", "kuka", "10,0,0"};
  auto tip = TipFromFlags(flags, 1, Eigen::Vector3d(0, 0, 999));
  ASSERT_TRUE(tip.ok()) << tip.status().message();
  EXPECT_LT((tip->tip_mm - Eigen::Vector3d(100, 210, 300)).norm(), 1e-12);
  // No --tool: the default (the session's offset).
  flags.tool.clear();
  tip = TipFromFlags(flags, 1, Eigen::Vector3d(0, 0, 50));
  ASSERT_TRUE(tip.ok());
  EXPECT_LT((tip->tip_mm - Eigen::Vector3d(100, 200, 350)).norm(), 1e-12);
}

TEST(PoseInput, FlagErrorsAreInvalidArgument) {
  for (const RobotPoseFlags& bad :
       {RobotPoseFlags{"1,2,3,0,0,0", "", ""}, RobotPoseFlags{"1,2,3,0,0,0", "comau", ""},
        RobotPoseFlags{"1,2,3,0,0", "fanuc", ""}, RobotPoseFlags{"1,2,3,1,0,0", "abb", ""},
        RobotPoseFlags{"1,2,3,1,0,0,0,0", "abb", ""}, RobotPoseFlags{"1,2,3,0,0,inf", "zyz", ""},
        RobotPoseFlags{"1,2,3,0,0,0", "yaskawa", "1,2,3,4"}}) {
    auto tip = TipFromFlags(bad, 2, Eigen::Vector3d::Zero());
    ASSERT_FALSE(tip.ok()) << bad.pose << " " << bad.convention;
    EXPECT_EQ(tip.status().code(), StatusCode::kInvalidArgument);
  }
  auto tip = TipFromFlags({"1,2,3,0,0", "fanuc", ""}, 2, Eigen::Vector3d::Zero());
  EXPECT_NE(tip.status().message().find("--pose2"), std::string::npos) << tip.status().message();
  EXPECT_NE(tip.status().message().find("X,Y,Z,W,P,R"), std::string::npos)
      << tip.status().message();
}

TEST(PoseInput, CsvMixesConventionsPerRowAndToolSources) {
  const std::string csv =
      "\xEF\xBB\xBF# robot 1 as poses, robot 2 as points\r\n"
      "point,pose1_x,pose1_y,pose1_z,pose1_a,pose1_b,pose1_c,pose1_q1,pose1_q2,pose1_q3,"
      "pose1_q4,convention1,p2_x,p2_y,p2_z,note\r\n"
      "1,100,200,300,90,0,0,,,,,KUKA,1,2,3,a\r\n"
      "2,100,200,300,,,,0.5,0.5,0.5,0.5,abb,4,5,6,b\r\n";
  ASSERT_TRUE(CsvHasPoseColumns(csv));
  PointPoseFlags defaults;
  const Eigen::Vector3d session[2] = {Eigen::Vector3d(10, 0, 0), Eigen::Vector3d::Zero()};
  auto file = ParsePosePointsCsv(csv, "m.csv", defaults, session);
  ASSERT_TRUE(file.ok()) << file.status().message();
  ASSERT_EQ(file->points.size(), 2u);
  EXPECT_TRUE(file->has_pose[0]);
  EXPECT_FALSE(file->has_pose[1]);
  // Session tool (10, 0, 0): KUKA Rz(90) -> +10 y; ABB (0.5,0.5,0.5,0.5) maps x to y.
  EXPECT_LT((file->points[0].b1_p_mm - Eigen::Vector3d(100, 210, 300)).norm(), 1e-9);
  EXPECT_LT((file->points[1].b1_p_mm - Eigen::Vector3d(100, 210, 300)).norm(), 1e-9);
  EXPECT_LT((file->points[1].b2_p_mm - Eigen::Vector3d(4, 5, 6)).norm(), 1e-12);
  ASSERT_TRUE(file->pose[0][0].has_value());
  EXPECT_FALSE(file->pose[1][0].has_value());
  EXPECT_EQ(file->lines[0], 3);
  EXPECT_EQ(file->Field(1, "note"), "b");

  // --tool1 replaces the session's; tool1_* columns replace both.
  defaults.robot[0].tool = "0,0,1";
  file = ParsePosePointsCsv(csv, "m.csv", defaults, session);
  ASSERT_TRUE(file.ok());
  EXPECT_LT((file->points[0].b1_p_mm - Eigen::Vector3d(100, 200, 301)).norm(), 1e-9);
  const std::string with_tool =
      "pose1_x,pose1_y,pose1_z,pose1_w,pose1_p,pose1_r,tool1_x,tool1_y,tool1_z,p2_x,p2_y,p2_z\n"
      "100,200,300,0,0,90,5,0,0,1,2,3\n";
  defaults.robot[0].convention = "fanuc";
  file = ParsePosePointsCsv(with_tool, "t.csv", defaults, session);
  ASSERT_TRUE(file.ok()) << file.status().message();
  EXPECT_LT((file->points[0].b1_p_mm - Eigen::Vector3d(100, 205, 300)).norm(), 1e-9);
}

TEST(PoseInput, CsvErrorsNameTheLineAndColumn) {
  PointPoseFlags defaults;
  auto error = [&](const std::string& csv) {
    auto file = ParsePosePointsCsv(csv, "e.csv", defaults, kNoTool);
    EXPECT_FALSE(file.ok()) << csv;
    return file.ok() ? std::string() : file.status().message();
  };
  const std::string head = "pose1_x,pose1_y,pose1_z,pose1_a,pose1_b,pose1_c,p2_x,p2_y,p2_z";
  EXPECT_NE(error(head + "\n1,2,3,0,0,0,1,2,3\n").find("e.csv:2: no convention"),
            std::string::npos);
  EXPECT_NE(error(head + ",convention1\n1,2,3,0,0,0,1,2,3,abb\n").find("pose1_q1"),
            std::string::npos);
  EXPECT_NE(error(head + ",convention1\n1,2,3,0,x,0,1,2,3,kuka\n").find("field pose1_b"),
            std::string::npos);
  EXPECT_NE(error(head + ",convention1\n1,2,3,0,0,0,1,2,3\n").find("expected 10 fields"),
            std::string::npos);
  EXPECT_NE(error(head + ",tool1_x,convention1\n1,2,3,0,0,0,1,2,3,4,kuka\n").find("tool1_x"),
            std::string::npos);
  EXPECT_NE(error("pose1_x,pose1_y,pose1_a,p2_x,p2_y,p2_z\n1,2,3,4,5,6\n").find("pose1_z"),
            std::string::npos);
  EXPECT_NE(error("p1_x,p1_y,p1_z\n1,2,3\n").find("robot 2"), std::string::npos);
  EXPECT_NE(error(head + ",convention1\n").find("no data rows"), std::string::npos);
  EXPECT_FALSE(CsvHasPoseColumns("# c\np1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n"));
}

// Found by fuzz_pose: finite but huge positions or tool offsets gave an Inf
// tool tip, which the server then called "not a finite number".
TEST(PoseInput, RefusesPositionsAndToolsBeyondTheCell) {
  for (const RobotPoseFlags& far : {RobotPoseFlags{"1e308,0,0,0,0,0", "kuka", ""},
                                    RobotPoseFlags{"0,0,0,0,0,0", "kuka", "0,1e308,0"},
                                    RobotPoseFlags{"0,0,0,0,0,0", "kuka", "0,0,100001"}}) {
    auto tip = TipFromFlags(far, 1, Eigen::Vector3d::Zero());
    ASSERT_FALSE(tip.ok()) << far.pose << " tool " << far.tool;
    EXPECT_NE(tip.status().message().find("100 m"), std::string::npos) << tip.status().message();
  }
  EXPECT_TRUE(TipFromFlags({"0,0,0,0,0,0", "kuka", "0,0,100000"}, 1, Eigen::Vector3d::Zero()).ok());

  const std::string head = "pose1_x,pose1_y,pose1_z,pose1_a,pose1_b,pose1_c,p2_x,p2_y,p2_z";
  PointPoseFlags defaults;
  defaults.robot[0].convention = "kuka";
  auto file = ParsePosePointsCsv(head + ",tool1_x,tool1_y,tool1_z\n0,0,0,0,0,0,1,2,3,0,0,-2e5\n",
                                 "t.csv", defaults, kNoTool);
  ASSERT_FALSE(file.ok());
  EXPECT_NE(file.status().message().find("t.csv:2: tool1_x"), std::string::npos)
      << file.status().message();
  defaults.robot[0].tool = "1e300,0,0";
  file = ParsePosePointsCsv(head + "\n0,0,0,0,0,0,1,2,3\n", "t.csv", defaults, kNoTool);
  ASSERT_FALSE(file.ok());
  EXPECT_NE(file.status().message().find("--tool1"), std::string::npos) << file.status().message();
}

}  // namespace
}  // namespace handclasp::cli
