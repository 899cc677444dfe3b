// `handclasp solve --points FILE --estimate-tools ...`: the base frame and
// the tool offsets from a file of flange poses, through the real binary.
#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <string>

#include "tests/cli/handclasp_cli_fixture.h"

namespace handclasp::cli_test {
namespace {

Eigen::Matrix3d Zyz(double phi_deg, double theta_deg, double psi_deg) {
  return Rz(Deg(phi_deg)) * Ry(Deg(theta_deg)) * Rz(Deg(psi_deg));
}

class HandclaspToolsCli : public HandclaspCli {
 protected:
  // Exact flange poses (ZYZ degrees) of 10 handclasps of a floor:floor cell
  // whose true tool offsets are kTool1/kTool2; wrists turned by up to 40 deg,
  // or with `robot1_about_z_only` robot 1's about its flange z axis only.
  std::string PoseCsv(unsigned seed = 5, bool robot1_about_z_only = false) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0, 1);
    std::string csv =
        "point,pose1_x,pose1_y,pose1_z,pose1_phi,pose1_theta,pose1_psi,"
        "pose2_x,pose2_y,pose2_z,pose2_phi,pose2_theta,pose2_psi\n";
    for (int i = 0; i < 10; ++i) {
      const Eigen::Vector3d p1(600 + 600 * u(rng), -400 + 800 * u(rng), 300 + 500 * u(rng));
      const Eigen::Vector3d p2 = kR.transpose() * (p1 - kT);
      double a1[3] = {0, 180, 0};
      if (robot1_about_z_only) {
        a1[2] = 360 * u(rng);
      } else {
        for (int k = 0; k < 3; ++k) a1[k] = k == 1 ? 180 - 40 * u(rng) : 360 * u(rng);
      }
      const double a2[3] = {360 * u(rng), 180 - 40 * u(rng), 360 * u(rng)};
      const Eigen::Vector3d f1 = p1 - Zyz(a1[0], a1[1], a1[2]) * kTool1;
      const Eigen::Vector3d f2 = p2 - Zyz(a2[0], a2[1], a2[2]) * kTool2;
      char line[640];
      std::snprintf(line, sizeof line,
                    "%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n",
                    i + 1, f1.x(), f1.y(), f1.z(), a1[0], a1[1], a1[2], f2.x(), f2.y(), f2.z(),
                    a2[0], a2[1], a2[2]);
      csv += line;
    }
    return csv;
  }
  const Eigen::Matrix3d kR = Rz(Deg(-44.5));
  const Eigen::Vector3d kT{1500.0, 200.0, 10.0};
  const Eigen::Vector3d kTool1{5.0, -3.0, 180.0};
  const Eigen::Vector3d kTool2{-2.0, 4.0, 215.0};
};

TEST_F(HandclaspToolsCli, RecoversTheBaseFrameAndBothOffsetsFromFlangePoses) {
  const std::string path = WriteFile("poses.csv", PoseCsv());
  // Nominal offsets 2-3 mm off the true ones.
  const nlohmann::json j =
      RunJson({"solve", "--points", path, "--mount", "floor:floor", "--convention1", "zyz",
               "--convention2", "zyz", "--tool1", "7,-3,178", "--tool2", "-2,6,217",
               "--estimate-tools", "1,2", "--method", "optimal", "--format", "json"});
  ASSERT_TRUE(j.is_object());
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(j["translation_mm"][i].get<double>(), kT[i], 1e-6);
  }
  ASSERT_EQ(j["tools"].size(), 2U);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(j["tools"][0]["offset_mm"][i].get<double>(), kTool1[i], 1e-6);
    EXPECT_NEAR(j["tools"][1]["offset_mm"][i].get<double>(), kTool2[i], 1e-6);
  }
  EXPECT_NEAR(j["tools"][0]["correction_mm"][0].get<double>(), -2.0, 1e-6);
  EXPECT_EQ(j["tools"][0]["robot"], 1);
  EXPECT_EQ(j["free_parameters"], 10);  // 1 angle + 3 + 6 offsets
  EXPECT_LT(j["max_residual_mm"].get<double>(), 1e-6);

  // The same without estimating: the nominal offsets leave mm residuals.
  const nlohmann::json nominal =
      RunJson({"solve", "--points", path, "--mount", "floor:floor", "--convention1", "zyz",
               "--convention2", "zyz", "--tool1", "7,-3,178", "--tool2", "-2,6,217", "--method",
               "optimal", "--format", "json"});
  EXPECT_GT(nominal["rms_residual_mm"].get<double>(), 1.0);
  EXPECT_TRUE(nominal["tools"].empty());
}

TEST_F(HandclaspToolsCli, TheTableShowsTheOffsetsAndTheirCorrection) {
  const std::string path = WriteFile("poses.csv", PoseCsv());
  const RunResult r = Run({"solve", "--points", path, "--mount", "floor:floor", "--convention1",
                           "zyz", "--convention2", "zyz", "--tool1", "7,-3,178", "--tool2",
                           "-2,6,217", "--estimate-tools", "1", "--tool-sigma-mm", "3"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("tool 1 offset (mm)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("correction (mm)"), std::string::npos);
  EXPECT_NE(r.out.find("prior sigma 3 mm"), std::string::npos);
  EXPECT_EQ(r.out.find("tool 2 offset"), std::string::npos);
}

// advise with the offsets estimated says how to turn the wrists; robot 1
// turning about its flange z axis only gets told to turn about x.
TEST_F(HandclaspToolsCli, AdviseSaysHowToTurnTheWrists) {
  const std::string shared = PoseCsv(9, /*robot1_about_z_only=*/true);
  const std::string path = WriteFile("shared.csv", shared);
  const nlohmann::json j =
      RunJson({"advise", "--points", path, "--mount", "floor:floor", "--convention1", "zyz",
               "--convention2", "zyz", "--tool1", "5,-3,180", "--tool2", "-2,4,215",
               "--estimate-tools", "1,2", "--format", "json"});
  ASSERT_EQ(j["tool_orientations"].size(), 2U) << j.dump();
  const std::string robot1 = j["tool_orientations"][0].get<std::string>();
  EXPECT_NE(robot1.find("robot 1: at the next handclasps turn the wrist about its flange x axis"),
            std::string::npos)
      << robot1;
  EXPECT_NE(robot1.find("not observable"), std::string::npos) << robot1;
  const std::string robot2 = j["tool_orientations"][1].get<std::string>();
  EXPECT_NE(robot2.find("robot 2: its flange orientations determine the tool offset"),
            std::string::npos)
      << robot2;
}

TEST_F(HandclaspToolsCli, APointsFileWithoutPosesIsAClearError) {
  const std::string path =
      WriteFile("points.csv", "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n1,2,3,4,5,6\n2,3,4,5,6,8\n");
  const RunResult r =
      Run({"solve", "--points", path, "--mount", "floor:floor", "--estimate-tools", "2"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--estimate-tools 2 needs the flange poses of robot 2"), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("pose2_x,pose2_y,pose2_z"), std::string::npos) << r.err;

  const RunResult bad =
      Run({"solve", "--points", path, "--mount", "floor:floor", "--estimate-tools", "3"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("1, 2 or 1,2"), std::string::npos) << bad.err;

  const RunResult sigma =
      Run({"solve", "--points", path, "--mount", "floor:floor", "--tool-sigma-mm", "2"});
  EXPECT_EQ(sigma.exit_code, 2);
  EXPECT_NE(sigma.err.find("--estimate-tools"), std::string::npos) << sigma.err;
}

}  // namespace
}  // namespace handclasp::cli_test
