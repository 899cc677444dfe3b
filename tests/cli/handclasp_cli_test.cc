// Runs the real `handclasp` binary on temporary CSV files and checks exit
// statuses, stderr messages and the JSON output.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace {

constexpr double kPi = 3.14159265358979323846;
// Exact synthetic data (17 significant digits in the CSV) must come back to
// rounding error.
constexpr double kExactTranslation_mm = 1e-6;
constexpr double kExactRotation = 1e-9;

double Deg(double deg) { return deg * kPi / 180.0; }
Eigen::Matrix3d Rz(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}
Eigen::Matrix3d Ry(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
}

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string Quote(const std::string& arg) {
  std::string q = "'";
  for (char c : arg) {
    if (c == '\'') {
      q += "'\\''";
    } else {
      q += c;
    }
  }
  return q + "'";
}

class HandclaspCli : public testing::Test {
 protected:
  void SetUp() override {
    char pattern[] = "/tmp/handclasp_cli_test.XXXXXX";
    ASSERT_NE(mkdtemp(pattern), nullptr);
    dir_ = pattern;
  }
  void TearDown() override { std::system(("rm -rf " + Quote(dir_)).c_str()); }

  std::string WriteFile(const std::string& name, const std::string& text) {
    const std::string path = dir_ + "/" + name;
    std::ofstream(path, std::ios::binary) << text;
    return path;
  }

  // Writes exact pairs p2 = R^T (p1 - t) for the given p1 positions.
  std::string WritePoints(const std::string& name,
                          const std::vector<Eigen::Vector3d>& b1_points,
                          const Eigen::Matrix3d& b1_R_b2,
                          const Eigen::Vector3d& b1_t_b2) {
    std::string text = "# synthetic\nid,p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n";
    char line[512];
    int id = 0;
    for (const Eigen::Vector3d& b1_p : b1_points) {
      const Eigen::Vector3d b2_p = b1_R_b2.transpose() * (b1_p - b1_t_b2);
      std::snprintf(line, sizeof(line),
                    "%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", ++id, b1_p.x(),
                    b1_p.y(), b1_p.z(), b2_p.x(), b2_p.y(), b2_p.z());
      text += line;
    }
    return WriteFile(name, text);
  }

  RunResult Run(const std::vector<std::string>& args,
                const std::string& env = "") {
    std::string command = env + " " + Quote(HANDCLASP_BINARY);
    for (const std::string& a : args) command += " " + Quote(a);
    const std::string out = dir_ + "/stdout", err = dir_ + "/stderr";
    command += " >" + Quote(out) + " 2>" + Quote(err);
    const int status = std::system(command.c_str());
    RunResult r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = ReadAll(out);
    r.err = ReadAll(err);
    return r;
  }

  nlohmann::json RunJson(const std::vector<std::string>& args) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(nlohmann::json::accept(r.out)) << r.out;
    if (!nlohmann::json::accept(r.out)) return nlohmann::json::object();
    return nlohmann::json::parse(r.out);
  }

  static std::vector<Eigen::Vector3d> RandomPoints(int n, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-500, 500);
    std::vector<Eigen::Vector3d> points;
    for (int i = 0; i < n; ++i) {
      points.emplace_back(700 + u(rng), u(rng), 800 + 0.8 * u(rng));
    }
    return points;
  }

  static void ExpectPose(const nlohmann::json& j, const Eigen::Matrix3d& r,
                         const Eigen::Vector3d& t) {
    ASSERT_TRUE(j.contains("translation_mm"));
    ASSERT_TRUE(j.contains("rotation"));
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(j["translation_mm"][i].get<double>(), t[i],
                  kExactTranslation_mm)
          << "axis " << i;
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(j["rotation"][i][k].get<double>(), r(i, k), kExactRotation)
            << "R(" << i << "," << k << ")";
      }
    }
  }

  std::string dir_;
};

// A member of the floor:wall family (tilt exactly 90 deg), for exact data.
const Eigen::Matrix3d kFloorWallR =
    Rz(Deg(150.0)) * Ry(Deg(90.0)) * Rz(Deg(-120.0));
const Eigen::Vector3d kFloorWallT(1303.3, -102.3, 1386.3);
// The paper's floor:wall true pose (Table 1), which the shipped example was
// generated from; its tilt is 89.874 deg, so it is NOT in the floor:wall
// family and a floor:wall fit is off by about 0.126 deg.
const Eigen::Matrix3d kPaperFloorWallR =
    Rz(Deg(180.0)) * Ry(Deg(89.874)) * Rz(Deg(-179.997));

TEST_F(HandclaspCli, JsonHasStableKeysAndTypes) {
  const std::string path =
      WritePoints("fw.csv", RandomPoints(7, 1), kFloorWallR, kFloorWallT);
  const nlohmann::json j = RunJson(
      {"solve", "--points", path, "--mount", "floor:wall", "--format", "json"});
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j.at("model"), "floor:wall");
  ASSERT_TRUE(j.at("tilt_deg").is_number());
  EXPECT_DOUBLE_EQ(j.at("tilt_deg").get<double>(), 90.0);
  EXPECT_EQ(j.at("estimator"), "optimal");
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
  const Eigen::Quaterniond quat(q[0].get<double>(), q[1].get<double>(),
                                q[2].get<double>(), q[3].get<double>());
  EXPECT_GE(q[0].get<double>(), 0.0);
  EXPECT_LT((quat.toRotationMatrix() - kFloorWallR).norm(), 1e-9);
  const auto& e = j["euler_zyz_deg"];
  const Eigen::Matrix3d from_euler = Rz(Deg(e[0].get<double>())) *
                                     Ry(Deg(e[1].get<double>())) *
                                     Rz(Deg(e[2].get<double>()));
  EXPECT_LT((from_euler - kFloorWallR).norm(), 1e-9);
  EXPECT_NEAR(e[1].get<double>(), 90.0, 1e-7);
}

TEST_F(HandclaspCli, ExactRoundTripFloorWall) {
  const std::string path =
      WritePoints("fw.csv", RandomPoints(12, 2), kFloorWallR, kFloorWallT);
  for (const char* method : {"optimal", "paper"}) {
    SCOPED_TRACE(method);
    const nlohmann::json j =
        RunJson({"--format", "json", "solve", "--points", path, "--mount",
                 "floor:wall", "--method", method});
    EXPECT_EQ(j.value("estimator", ""), method);
    ExpectPose(j, kFloorWallR, kFloorWallT);
  }
}

TEST_F(HandclaspCli, ExactRoundTripFloorFloorAndGeneral) {
  const Eigen::Matrix3d r_ff = Rz(Deg(-123.4));
  const Eigen::Vector3d t_ff(1800, 250, 40);
  const std::string ff = WritePoints("ff.csv", RandomPoints(5, 3), r_ff, t_ff);
  const nlohmann::json j_ff = RunJson(
      {"solve", "--points", ff, "--mount", "floor:floor", "--format", "json"});
  ExpectPose(j_ff, r_ff, t_ff);
  EXPECT_EQ(j_ff.value("free_parameters", 0), 4);

  const Eigen::Matrix3d r_g =
      Eigen::AngleAxisd(2.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized())
          .toRotationMatrix();
  const Eigen::Vector3d t_g(-300.5, 1200.25, 77.125);
  const std::string g = WritePoints("g.csv", RandomPoints(6, 4), r_g, t_g);
  const nlohmann::json j_g = RunJson(
      {"solve", "--points", g, "--mount", "general", "--format", "json"});
  ExpectPose(j_g, r_g, t_g);
  EXPECT_TRUE(j_g.at("tilt_deg").is_null());
  EXPECT_EQ(j_g.value("free_parameters", 0), 6);
}

TEST_F(HandclaspCli, TiltOverride) {
  const Eigen::Matrix3d r = Rz(Deg(30)) * Ry(Deg(45)) * Rz(Deg(-60));
  const Eigen::Vector3d t(100, 200, 300);
  const std::string path = WritePoints("t.csv", RandomPoints(6, 5), r, t);
  const nlohmann::json j =
      RunJson({"solve", "--points", path, "--mount", "general", "--tilt-deg",
               "45", "--format", "json"});
  ExpectPose(j, r, t);
  ASSERT_TRUE(j.at("tilt_deg").is_number());
  EXPECT_DOUBLE_EQ(j.at("tilt_deg").get<double>(), 45.0);
  EXPECT_EQ(j.value("free_parameters", 0), 5);
}

TEST_F(HandclaspCli, GlobalFlagsBeforeAndAfterTheSubcommand) {
  const std::string path =
      WritePoints("fw.csv", RandomPoints(6, 6), kFloorWallR, kFloorWallT);
  const std::vector<std::vector<std::string>> forms = {
      {"--format", "json", "--server", "h:1", "--timeout", "3", "solve",
       "--points", path, "--mount", "floor:wall"},
      {"solve", "--points", path, "--format", "json", "--mount", "floor:wall",
       "--timeout", "2.5", "--server", "h:2"},
      {"--timeout", "4", "solve", "--format=json", "--points", path, "--mount",
       "floor:wall", "--server=h:3"},
  };
  for (const auto& args : forms) {
    const nlohmann::json j = RunJson(args);
    ExpectPose(j, kFloorWallR, kFloorWallT);
  }
  // Table is the default; an invalid global flag value fails in either place.
  const RunResult table =
      Run({"solve", "--points", path, "--mount", "floor:wall"});
  EXPECT_EQ(table.exit_code, 0) << table.err;
  EXPECT_FALSE(nlohmann::json::accept(table.out));
  EXPECT_EQ(Run({"--format", "xml", "solve", "--points", path, "--mount",
                 "floor:wall"})
                .exit_code,
            2);
  EXPECT_EQ(Run({"solve", "--points", path, "--mount", "floor:wall",
                 "--timeout", "-1"})
                .exit_code,
            2);
}

TEST_F(HandclaspCli, TableShowsPoseAndAlignedResiduals) {
  const std::string path =
      WritePoints("fw.csv", RandomPoints(11, 7), kFloorWallR, kFloorWallT);
  const RunResult r = Run({"solve", "--points", path, "--mount", "floor:wall"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("floor:wall"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("optimal"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("x 1303.300   y -102.300   z 1386.300"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("phi  150.0000   theta   90.0000   psi -120.0000"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("rms residual (mm)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("max residual (mm)"), std::string::npos) << r.out;
  // Header then one row per point; data lines start after the comment and
  // the CSV header (file lines 3..13); columns right-aligned.
  const size_t header = r.out.find(" #  line  residual_mm\n");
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
    ASSERT_EQ(
        std::sscanf(line.c_str(), "%d %d %lf", &index, &file_line, &residual),
        3)
        << line;
    EXPECT_EQ(index, i);
    EXPECT_EQ(file_line, i + 2);
    EXPECT_EQ(residual, 0.0);
  }
}

TEST_F(HandclaspCli, BadMountMethodAndFlagsAreInvalidArguments) {
  const std::string path =
      WritePoints("fw.csv", RandomPoints(6, 8), kFloorWallR, kFloorWallT);
  RunResult r = Run({"solve", "--points", path, "--mount", "floor:roof"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("handclasp: error: --mount floor:roof: ", 0), 0u)
      << r.err;
  EXPECT_TRUE(r.out.empty());

  r = Run({"solve", "--points", path, "--mount", "floor:wall", "--method",
           "magic"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("handclasp: error: --method magic: ", 0), 0u) << r.err;

  r = Run({"solve", "--points", path});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--mount MODEL is required"), std::string::npos)
      << r.err;

  r = Run({"solve", "--mount", "floor:wall"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err,
            "handclasp: error: give --points FILE for an offline solve or "
            "--cell/--session for a server solve\n");

  r = Run({"solve", "--points", path, "--mount", "floor:wall", "--bogus"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--bogus"), std::string::npos) << r.err;

  r = Run({});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("handclasp: error: ", 0), 0u) << r.err;

  r = Run(
      {"solve", "--points", dir_ + "/missing.csv", "--mount", "floor:wall"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err, "handclasp: error: cannot open " + dir_ +
                       "/missing.csv: No such file or directory\n");

  r = Run(
      {"solve", "--points", path, "--mount", "general", "--tilt-deg", "nan"});
  EXPECT_EQ(r.exit_code, 2);

  EXPECT_EQ(Run({"--help"}).exit_code, 0);
  EXPECT_EQ(Run({"solve", "--help"}).exit_code, 0);
}

TEST_F(HandclaspCli, NanInCsvNamesLineAndField) {
  const std::string path = WriteFile("points.csv",
                                     "# comment\n"
                                     "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n"
                                     "0,0,0,1,1,1\n"
                                     "100,0,0,1,101,1\n"
                                     "\n"
                                     "0,100,0,-99,1,nan\n");
  const RunResult r = Run({"solve", "--points", path, "--mount", "general"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err, "handclasp: error: " + path +
                       ":6: field p2_z: \"nan\" is not finite (NaN and Inf "
                       "are refused)\n");
}

TEST_F(HandclaspCli, CoreRowErrorsMapToFileLines) {
  // 2e5 mm is beyond the core's coordinate range; the core names the row and
  // field, the CLI turns the row into the file line.
  const std::string path = WriteFile("points.csv",
                                     "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n"
                                     "# comment\n"
                                     "0,0,0,1,1,1\n"
                                     "100,0,0,1,101,1\n"
                                     "0,100,0,-99,1,1\n"
                                     "0,0,100,1,1,101\n"
                                     "200000,0,0,1,1,1\n");
  const RunResult r = Run({"solve", "--points", path, "--mount", "general"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(r.err.rfind("handclasp: error: " + path + ":7: field p1_x: ", 0),
            0u)
      << r.err;
}

TEST_F(HandclaspCli, OnePointFloorFloorIsFailedPrecondition) {
  const std::string path = WriteFile(
      "one.csv", "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n100,200,300,1,2,3\n");
  const RunResult r =
      Run({"solve", "--points", path, "--mount", "floor:floor"});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_EQ(r.err.rfind("handclasp: error: " + path + ": ", 0), 0u) << r.err;
  EXPECT_TRUE(r.out.empty());
}

TEST_F(HandclaspCli, VerticalLineFloorFloorIsFailedPrecondition) {
  const Eigen::Matrix3d r = Rz(Deg(40));
  const Eigen::Vector3d t(1000, 0, 0);
  const std::string path = WritePoints(
      "vertical.csv",
      {Eigen::Vector3d(500, 100, 200), Eigen::Vector3d(500, 100, 600),
       Eigen::Vector3d(500, 100, 1000)},
      r, t);
  const RunResult res =
      Run({"solve", "--points", path, "--mount", "floor:floor"});
  EXPECT_EQ(res.exit_code, 3) << res.out;
  EXPECT_EQ(res.err.rfind("handclasp: error: ", 0), 0u) << res.err;
}

TEST_F(HandclaspCli, CollinearHorizontalFloorFloorSolves) {
  const Eigen::Matrix3d r = Rz(Deg(170));
  const Eigen::Vector3d t(1500, -200, 30);
  const std::string path = WritePoints(
      "line.csv",
      {Eigen::Vector3d(400, 0, 500), Eigen::Vector3d(700, 100, 500),
       Eigen::Vector3d(1000, 200, 500), Eigen::Vector3d(1300, 300, 500)},
      r, t);
  const nlohmann::json j = RunJson({"solve", "--points", path, "--mount",
                                    "floor:floor", "--format", "json"});
  ExpectPose(j, r, t);
  // The same points do not determine a free rotation.
  EXPECT_EQ(Run({"solve", "--points", path, "--mount", "general"}).exit_code,
            3);
}

// The shipped examples solve near the pose they were generated from.
TEST_F(HandclaspCli, ShippedExamplesSolveNearTheirTruePose) {
  const std::string examples =
      std::string(HANDCLASP_SOURCE_DIR) + "/deploy/examples/";
  struct Case {
    std::string file, mount;
    Eigen::Matrix3d r;
    Eigen::Vector3d t;
    size_t rows;
  };
  const std::vector<Case> cases = {
      {"floor_wall_12.csv", "floor:wall", kPaperFloorWallR, kFloorWallT, 12},
      {"floor_floor_8.csv", "floor:floor", Rz(Deg(175)),
       Eigen::Vector3d(1800, 250, 40), 8},
  };
  for (const Case& c : cases) {
    for (const char* method : {"optimal", "paper"}) {
      SCOPED_TRACE(c.file + " " + method);
      const nlohmann::json j =
          RunJson({"solve", "--points", examples + c.file, "--mount", c.mount,
                   "--method", method, "--format", "json"});
      ASSERT_TRUE(j.contains("translation_mm"));
      ASSERT_EQ(j.at("residuals_mm").size(), c.rows);
      Eigen::Matrix3d r;
      for (int i = 0; i < 3; ++i) {
        // 0.5 mm noise on both readings of ~10 points: a few mm at most.
        EXPECT_NEAR(j["translation_mm"][i].get<double>(), c.t[i], 5.0);
        for (int k = 0; k < 3; ++k) r(i, k) = j["rotation"][i][k].get<double>();
      }
      const double angle_deg =
          Eigen::AngleAxisd(r.transpose() * c.r).angle() * 180 / kPi;
      EXPECT_LT(angle_deg, 0.3);
      EXPECT_GT(j.at("rms_residual_mm").get<double>(), 0.1);
      EXPECT_LT(j.at("rms_residual_mm").get<double>(), 2.0);
    }
  }
}

}  // namespace
