// The offline `solve` through the real `handclasp` binary
// (handclasp_cli_fixture.h): the JSON keys and types, exact round trips, the
// tilt override, the global flags, the table, and the shipped examples.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/cli/handclasp_cli_fixture.h"

namespace handclasp::cli_test {
namespace {

TEST_F(HandclaspCli, JsonHasStableKeysAndTypes) {
  const std::string path = WritePoints("fw.csv", RandomPoints(7, 1), kFloorWallR, kFloorWallT);
  const nlohmann::json j =
      RunJson({"solve", "--points", path, "--mount", "floor:wall", "--format", "json"});
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j.at("model"), "floor:wall");
  ASSERT_TRUE(j.at("tilt_deg").is_number());
  EXPECT_DOUBLE_EQ(j.at("tilt_deg").get<double>(), 90.0);
  // The default method is auto; 7 points are 4 more than floor:wall needs.
  EXPECT_EQ(j.at("estimator"), "robust");
  EXPECT_EQ(j.at("method_requested"), "auto");
  ASSERT_TRUE(j.at("rotation").is_array());
  ASSERT_EQ(j.at("rotation").size(), 3u);
  for (const auto& row : j.at("rotation")) {
    ASSERT_EQ(row.size(), 3u);
    for (const auto& v : row) EXPECT_TRUE(v.is_number_float());
  }
  ASSERT_EQ(j.at("translation_mm").size(), 3u);
  ASSERT_EQ(j.at("quaternion_wxyz").size(), 4u);
  ASSERT_EQ(j.at("euler_zyz_deg").size(), 3u);
  for (const char* key : {"rms_residual_mm", "max_residual_mm", "rss_mm2"}) {
    ASSERT_TRUE(j.at(key).is_number()) << key;
    EXPECT_LT(j.at(key).get<double>(), 1e-6) << key;
  }
  ASSERT_TRUE(j.at("residuals_mm").is_array());
  EXPECT_EQ(j.at("residuals_mm").size(), 7u);
  EXPECT_EQ(j.at("points_used"), 7);
  EXPECT_EQ(j.at("free_parameters"), 5);
  EXPECT_EQ(j.at("family"), "Rz(phi)*Ry(90)*Rz(psi)");
  ASSERT_TRUE(j.at("solver").is_object());
  EXPECT_TRUE(j["solver"].at("method").is_string());
  EXPECT_TRUE(j["solver"].at("iterations").is_number_integer());
  EXPECT_TRUE(j["solver"].at("converged").is_boolean());
  EXPECT_TRUE(j["solver"].at("report").is_string());
  EXPECT_EQ(j.at("input"), path);

  // Quaternion and Euler angles describe the same rotation as the matrix.
  const auto& q = j["quaternion_wxyz"];
  const Eigen::Quaterniond quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                                q[3].get<double>());
  EXPECT_GE(q[0].get<double>(), 0.0);
  EXPECT_LT((quat.toRotationMatrix() - kFloorWallR).norm(), 1e-9);
  const auto& e = j["euler_zyz_deg"];
  const Eigen::Matrix3d from_euler =
      Rz(Deg(e[0].get<double>())) * Ry(Deg(e[1].get<double>())) * Rz(Deg(e[2].get<double>()));
  EXPECT_LT((from_euler - kFloorWallR).norm(), 1e-9);
  EXPECT_NEAR(e[1].get<double>(), 90.0, 1e-7);
}

TEST_F(HandclaspCli, ExactRoundTripFloorWall) {
  const std::string path = WritePoints("fw.csv", RandomPoints(12, 2), kFloorWallR, kFloorWallT);
  for (const char* method : {"optimal", "paper"}) {
    SCOPED_TRACE(method);
    const nlohmann::json j = RunJson({"--format", "json", "solve", "--points", path, "--mount",
                                      "floor:wall", "--method", method});
    EXPECT_EQ(j.value("estimator", ""), method);
    ExpectPose(j, kFloorWallR, kFloorWallT);
  }
}

TEST_F(HandclaspCli, ExactRoundTripFloorFloorAndGeneral) {
  const Eigen::Matrix3d r_ff = Rz(Deg(-123.4));
  const Eigen::Vector3d t_ff(1800, 250, 40);
  const std::string ff = WritePoints("ff.csv", RandomPoints(5, 3), r_ff, t_ff);
  const nlohmann::json j_ff =
      RunJson({"solve", "--points", ff, "--mount", "floor:floor", "--format", "json"});
  ExpectPose(j_ff, r_ff, t_ff);
  EXPECT_EQ(j_ff.value("free_parameters", 0), 4);

  const Eigen::Matrix3d r_g =
      Eigen::AngleAxisd(2.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  const Eigen::Vector3d t_g(-300.5, 1200.25, 77.125);
  const std::string g = WritePoints("g.csv", RandomPoints(6, 4), r_g, t_g);
  const nlohmann::json j_g =
      RunJson({"solve", "--points", g, "--mount", "general", "--format", "json"});
  ExpectPose(j_g, r_g, t_g);
  EXPECT_TRUE(j_g.at("tilt_deg").is_null());
  EXPECT_EQ(j_g.value("free_parameters", 0), 6);
}

TEST_F(HandclaspCli, TiltOverride) {
  const Eigen::Matrix3d r = Rz(Deg(30)) * Ry(Deg(45)) * Rz(Deg(-60));
  const Eigen::Vector3d t(100, 200, 300);
  const std::string path = WritePoints("t.csv", RandomPoints(6, 5), r, t);
  const nlohmann::json j = RunJson(
      {"solve", "--points", path, "--mount", "general", "--tilt-deg", "45", "--format", "json"});
  ExpectPose(j, r, t);
  ASSERT_TRUE(j.at("tilt_deg").is_number());
  EXPECT_DOUBLE_EQ(j.at("tilt_deg").get<double>(), 45.0);
  EXPECT_EQ(j.value("free_parameters", 0), 5);
}

TEST_F(HandclaspCli, GlobalFlagsBeforeAndAfterTheSubcommand) {
  const std::string path = WritePoints("fw.csv", RandomPoints(6, 6), kFloorWallR, kFloorWallT);
  const std::vector<std::vector<std::string>> forms = {
      {"--format", "json", "--server", "h:1", "--timeout", "3", "solve", "--points", path,
       "--mount", "floor:wall"},
      {"solve", "--points", path, "--format", "json", "--mount", "floor:wall", "--timeout", "2.5",
       "--server", "h:2"},
      {"--timeout", "4", "solve", "--format=json", "--points", path, "--mount", "floor:wall",
       "--server=h:3"},
  };
  for (const auto& args : forms) {
    const nlohmann::json j = RunJson(args);
    ExpectPose(j, kFloorWallR, kFloorWallT);
  }
  // Table is the default; an invalid global flag value fails in either place.
  const RunResult table = Run({"solve", "--points", path, "--mount", "floor:wall"});
  EXPECT_EQ(table.exit_code, 0) << table.err;
  EXPECT_FALSE(nlohmann::json::accept(table.out));
  EXPECT_EQ(Run({"--format", "xml", "solve", "--points", path, "--mount", "floor:wall"}).exit_code,
            2);
  EXPECT_EQ(Run({"solve", "--points", path, "--mount", "floor:wall", "--timeout", "-1"}).exit_code,
            2);
}

TEST_F(HandclaspCli, TableShowsPoseAndAlignedResiduals) {
  const std::string path = WritePoints("fw.csv", RandomPoints(11, 7), kFloorWallR, kFloorWallT);
  const RunResult r =
      Run({"solve", "--points", path, "--mount", "floor:wall", "--method", "optimal"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("floor:wall"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("optimal"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("x 1303.300   y -102.300   z 1386.300"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("phi  150.0000   theta   90.0000   psi -120.0000"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("rms residual (mm)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("max residual (mm)"), std::string::npos) << r.out;
  // Header then one row per point; data lines start after the comment and
  // the CSV header (file lines 3..13); columns right-aligned.
  const size_t header = r.out.find(" #  line  residual_mm  outlier\n");
  ASSERT_NE(header, std::string::npos) << r.out;
  std::istringstream rows(r.out.substr(header));
  std::string line;
  std::getline(rows, line);
  const size_t width = line.size();
  for (int i = 1; i <= 11; ++i) {
    ASSERT_TRUE(std::getline(rows, line));
    EXPECT_EQ(line.size(), width) << line;
    int index = 0, file_line = 0;
    double residual = -1;
    ASSERT_EQ(std::sscanf(line.c_str(), "%d %d %lf", &index, &file_line, &residual), 3) << line;
    EXPECT_EQ(index, i);
    EXPECT_EQ(file_line, i + 2);
    EXPECT_EQ(residual, 0.0);
  }
}

// The shipped examples solve near the pose they were generated from.
// The shipped examples solve near the pose they were generated from.
// The shipped floor:wall example lies on the family; its twin with the
// paper's 89.874 deg wall robot is flagged by the installation check, and
// only that one.
TEST_F(HandclaspCli, InstallationCheckTellsTheShippedExamplesApart) {
  const std::string examples = std::string(HANDCLASP_SOURCE_DIR) + "/deploy/examples/";
  for (const char* method : {"optimal", "auto"}) {
    const nlohmann::json nominal =
        RunJson({"solve", "--points", examples + "floor_wall_12.csv", "--mount", "floor:wall",
                 "--method", method, "--format", "json"});
    EXPECT_TRUE(nominal["diagnostics"]["installation_check"]["consistent"].get<bool>()) << method;
    EXPECT_TRUE(nominal["outliers"].empty()) << method;
    const nlohmann::json tilted =
        RunJson({"solve", "--points", examples + "floor_wall_paper_tilt_12.csv", "--mount",
                 "floor:wall", "--method", method, "--format", "json"});
    const auto& check = tilted["diagnostics"]["installation_check"];
    EXPECT_FALSE(check["consistent"].get<bool>()) << method;
    EXPECT_NEAR(check["estimated_tilt_deg"].get<double>(), 89.874, 0.1) << method;
  }
}

TEST_F(HandclaspCli, ShippedExamplesSolveNearTheirTruePose) {
  const std::string examples = std::string(HANDCLASP_SOURCE_DIR) + "/deploy/examples/";
  struct Case {
    std::string file, mount;
    Eigen::Matrix3d r;
    Eigen::Vector3d t;
    size_t rows;
  };
  const std::vector<Case> cases = {
      {"floor_wall_12.csv", "floor:wall", kNominalFloorWallR, kFloorWallT, 12},
      {"floor_wall_paper_tilt_12.csv", "floor:wall", kPaperFloorWallR, kFloorWallT, 12},
      {"floor_floor_8.csv", "floor:floor", Rz(Deg(175)), Eigen::Vector3d(1800, 250, 40), 8},
  };
  for (const Case& c : cases) {
    for (const char* method : {"optimal", "paper"}) {
      SCOPED_TRACE(c.file + " " + method);
      const nlohmann::json j = RunJson({"solve", "--points", examples + c.file, "--mount", c.mount,
                                        "--method", method, "--format", "json"});
      ASSERT_TRUE(j.contains("translation_mm"));
      ASSERT_EQ(j.at("residuals_mm").size(), c.rows);
      Eigen::Matrix3d r;
      for (int i = 0; i < 3; ++i) {
        // 0.5 mm noise on both readings of ~10 points: a few mm at most.
        EXPECT_NEAR(j["translation_mm"][i].get<double>(), c.t[i], 5.0);
        for (int k = 0; k < 3; ++k) r(i, k) = j["rotation"][i][k].get<double>();
      }
      const double angle_deg = Eigen::AngleAxisd(r.transpose() * c.r).angle() * 180 / kPi;
      EXPECT_LT(angle_deg, 0.3);
      EXPECT_GT(j.at("rms_residual_mm").get<double>(), 0.1);
      EXPECT_LT(j.at("rms_residual_mm").get<double>(), 2.0);
    }
  }
}

}  // namespace
}  // namespace handclasp::cli_test
