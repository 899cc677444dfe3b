// Runs the real `handclasp` binary on temporary CSV files and checks exit
// statuses, stderr messages and the JSON output.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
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

  // One handclasp: robot 1's reading and robot 2's reading of one position.
  struct Pair {
    Eigen::Vector3d b1_p;
    Eigen::Vector3d b2_p;
  };

  // Exact pairs p2 = R^T (p1 - t) for the given p1 positions.
  static std::vector<Pair> ExactPairs(const std::vector<Eigen::Vector3d>& b1_points,
                                      const Eigen::Matrix3d& b1_R_b2,
                                      const Eigen::Vector3d& b1_t_b2) {
    std::vector<Pair> pairs;
    for (const Eigen::Vector3d& b1_p : b1_points) {
      pairs.push_back({b1_p, b1_R_b2.transpose() * (b1_p - b1_t_b2)});
    }
    return pairs;
  }

  // Adds N(0, sigma^2) to every coordinate of both readings.
  static std::vector<Pair> WithNoise(std::vector<Pair> pairs, double sigma_mm, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, sigma_mm);
    for (Pair& p : pairs) {
      for (int i = 0; i < 3; ++i) {
        p.b1_p[i] += noise(rng);
        p.b2_p[i] += noise(rng);
      }
    }
    return pairs;
  }

  // Writes the pairs after a comment line and the header, so that data row i
  // (0-based) is file line i + 3.
  std::string WritePairs(const std::string& name, const std::vector<Pair>& pairs) {
    std::string text = "# synthetic\nid,p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n";
    char line[512];
    int id = 0;
    for (const Pair& p : pairs) {
      std::snprintf(line, sizeof(line), "%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", ++id,
                    p.b1_p.x(), p.b1_p.y(), p.b1_p.z(), p.b2_p.x(), p.b2_p.y(), p.b2_p.z());
      text += line;
    }
    return WriteFile(name, text);
  }

  // Writes exact pairs p2 = R^T (p1 - t) for the given p1 positions.
  std::string WritePoints(const std::string& name, const std::vector<Eigen::Vector3d>& b1_points,
                          const Eigen::Matrix3d& b1_R_b2, const Eigen::Vector3d& b1_t_b2) {
    return WritePairs(name, ExactPairs(b1_points, b1_R_b2, b1_t_b2));
  }

  RunResult Run(const std::vector<std::string>& args, const std::string& env = "") {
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
      EXPECT_NEAR(j["translation_mm"][i].get<double>(), t[i], kExactTranslation_mm) << "axis " << i;
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(j["rotation"][i][k].get<double>(), r(i, k), kExactRotation)
            << "R(" << i << "," << k << ")";
      }
    }
  }

  std::string dir_;
};

// A member of the floor:wall family (tilt exactly 90 deg), for exact data.
const Eigen::Matrix3d kFloorWallR = Rz(Deg(150.0)) * Ry(Deg(90.0)) * Rz(Deg(-120.0));
const Eigen::Vector3d kFloorWallT(1303.3, -102.3, 1386.3);
// The paper's floor:wall true pose (Table 1), which the shipped example was
// generated from; its tilt is 89.874 deg, so it is NOT in the floor:wall
// family and a floor:wall fit is off by about 0.126 deg.
const Eigen::Matrix3d kPaperFloorWallR = Rz(Deg(180.0)) * Ry(Deg(89.874)) * Rz(Deg(-179.997));
const Eigen::Matrix3d kNominalFloorWallR = Rz(Deg(180.0)) * Ry(Deg(90.0)) * Rz(Deg(-179.997));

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

TEST_F(HandclaspCli, BadMountMethodAndFlagsAreInvalidArguments) {
  const std::string path = WritePoints("fw.csv", RandomPoints(6, 8), kFloorWallR, kFloorWallT);
  RunResult r = Run({"solve", "--points", path, "--mount", "floor:roof"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("handclasp: error: --mount floor:roof: ", 0), 0u) << r.err;
  EXPECT_TRUE(r.out.empty());

  r = Run({"solve", "--points", path, "--mount", "floor:wall", "--method", "magic"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err.rfind("handclasp: error: --method magic: ", 0), 0u) << r.err;

  r = Run({"solve", "--points", path});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--mount MODEL is required"), std::string::npos) << r.err;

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

  r = Run({"solve", "--points", dir_ + "/missing.csv", "--mount", "floor:wall"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err,
            "handclasp: error: cannot open " + dir_ + "/missing.csv: No such file or directory\n");

  r = Run({"solve", "--points", path, "--mount", "general", "--tilt-deg", "nan"});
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
  EXPECT_EQ(r.err.rfind("handclasp: error: " + path + ":7: field p1_x: ", 0), 0u) << r.err;
}

TEST_F(HandclaspCli, OnePointFloorFloorIsFailedPrecondition) {
  const std::string path =
      WriteFile("one.csv", "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n100,200,300,1,2,3\n");
  const RunResult r = Run({"solve", "--points", path, "--mount", "floor:floor"});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_EQ(r.err.rfind("handclasp: error: " + path + ": ", 0), 0u) << r.err;
  EXPECT_TRUE(r.out.empty());
}

TEST_F(HandclaspCli, VerticalLineFloorFloorIsFailedPrecondition) {
  const Eigen::Matrix3d r = Rz(Deg(40));
  const Eigen::Vector3d t(1000, 0, 0);
  const std::string path =
      WritePoints("vertical.csv",
                  {Eigen::Vector3d(500, 100, 200), Eigen::Vector3d(500, 100, 600),
                   Eigen::Vector3d(500, 100, 1000)},
                  r, t);
  const RunResult res = Run({"solve", "--points", path, "--mount", "floor:floor"});
  EXPECT_EQ(res.exit_code, 3) << res.out;
  EXPECT_EQ(res.err.rfind("handclasp: error: ", 0), 0u) << res.err;
}

TEST_F(HandclaspCli, CollinearHorizontalFloorFloorSolves) {
  const Eigen::Matrix3d r = Rz(Deg(170));
  const Eigen::Vector3d t(1500, -200, 30);
  const std::string path =
      WritePoints("line.csv",
                  {Eigen::Vector3d(400, 0, 500), Eigen::Vector3d(700, 100, 500),
                   Eigen::Vector3d(1000, 200, 500), Eigen::Vector3d(1300, 300, 500)},
                  r, t);
  const nlohmann::json j =
      RunJson({"solve", "--points", path, "--mount", "floor:floor", "--format", "json"});
  ExpectPose(j, r, t);
  // The same points do not determine a free rotation.
  EXPECT_EQ(Run({"solve", "--points", path, "--mount", "general"}).exit_code, 3);
}

// The shipped examples solve near the pose they were generated from.
// The shipped floor:wall example lies on the family; its twin with the
// paper's 89.874 deg wall robot is flagged by the installation check, and
// only that one.
TEST_F(HandclaspCli, InstallationCheckTellsTheShippedExamplesApart) {
  const std::string examples = std::string(HANDCLASP_SOURCE_DIR) + "/deploy/examples/";
  for (const char* method : {"optimal", "auto"}) {
    const nlohmann::json nominal = RunJson({"solve", "--points", examples + "floor_wall_12.csv",
                                            "--mount", "floor:wall", "--method", method,
                                            "--format", "json"});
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

// ---------------------------------------------------------------------------
// Estimator choice, robust fits, uncertainty, diagnostics and advice.

bool Contains(const nlohmann::json& array, int value) {
  for (const auto& v : array) {
    if (v.is_number_integer() && v.get<int>() == value) return true;
  }
  return false;
}

bool AnyContains(const nlohmann::json& strings, const std::string& word) {
  for (const auto& s : strings) {
    if (s.is_string() && s.get<std::string>().find(word) != std::string::npos) return true;
  }
  return false;
}

void ExpectVector3OfNumbers(const nlohmann::json& v, const std::string& what) {
  ASSERT_TRUE(v.is_array()) << what << ": " << v;
  ASSERT_EQ(v.size(), 3u) << what;
  for (const auto& x : v) EXPECT_TRUE(x.is_number()) << what << ": " << v;
}

TEST_F(HandclaspCli, JsonHasUncertaintyDiagnosticsAndRobustKeys) {
  const std::string path = WritePairs(
      "fw.csv", WithNoise(ExactPairs(RandomPoints(12, 11), kFloorWallR, kFloorWallT), 0.3, 11));
  const nlohmann::json j =
      RunJson({"solve", "--points", path, "--mount", "floor:wall", "--format", "json"});
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j.at("estimator"), "robust");
  EXPECT_EQ(j.at("method_requested"), "auto");

  ASSERT_TRUE(j.at("outliers").is_array());
  ASSERT_TRUE(j.at("outlier_lines").is_array());
  EXPECT_EQ(j["outlier_lines"].size(), j["outliers"].size());
  const nlohmann::json& robust = j.at("robust");
  ASSERT_TRUE(robust.is_object()) << robust;
  EXPECT_TRUE(robust.at("scale_mm").is_number());
  EXPECT_GT(robust["scale_mm"].get<double>(), 0.0);
  EXPECT_TRUE(robust.at("threshold_mm").is_number());
  EXPECT_GT(robust["threshold_mm"].get<double>(), robust["scale_mm"].get<double>());
  EXPECT_TRUE(robust.at("iterations").is_number_integer());
  EXPECT_GE(robust["iterations"].get<int>(), 1);
  ASSERT_TRUE(robust.at("outliers").is_array());
  EXPECT_EQ(robust["outliers"].size(), j["outliers"].size());

  ExpectVector3OfNumbers(j.at("translation_ci95_mm"), "translation_ci95_mm");
  for (const auto& half_width : j["translation_ci95_mm"]) {
    EXPECT_GT(half_width.get<double>(), 0.0);
    EXPECT_LT(half_width.get<double>(), 5.0);
  }
  ASSERT_TRUE(j.at("rotation_ci95_deg").is_number());
  EXPECT_GT(j["rotation_ci95_deg"].get<double>(), 0.0);
  EXPECT_LT(j["rotation_ci95_deg"].get<double>(), 1.0);

  const nlohmann::json& u = j.at("uncertainty");
  ASSERT_TRUE(u.is_object());
  EXPECT_EQ(u.at("source"), "residuals");
  EXPECT_TRUE(u.at("residual_sigma_mm").is_number());
  ASSERT_TRUE(u.at("dof").is_number_integer()) << u;
  EXPECT_EQ(u["dof"].get<int>(), 3 * j.at("points_used").get<int>() - 5);

  ASSERT_TRUE(j.at("warnings").is_array());
  for (const auto& w : j["warnings"]) EXPECT_TRUE(w.is_string());

  const nlohmann::json& d = j.at("diagnostics");
  ASSERT_TRUE(d.is_object());
  EXPECT_TRUE(d.at("redundancy").is_number_integer());
  EXPECT_EQ(d["redundancy"], u["dof"]);
  EXPECT_TRUE(d.at("condition_number").is_number());
  EXPECT_TRUE(d.at("weakest_direction").is_null() || d["weakest_direction"].is_string());
  ASSERT_TRUE(d.at("duplicate_points").is_array());
  EXPECT_TRUE(d["duplicate_points"].empty());
  const nlohmann::json& check = d.at("installation_check");
  ASSERT_TRUE(check.is_object()) << d;
  EXPECT_DOUBLE_EQ(check.at("declared_tilt_deg").get<double>(), 90.0);
  EXPECT_NEAR(check.at("estimated_tilt_deg").get<double>(), 90.0, 0.5);
  EXPECT_TRUE(check.at("ci95_deg").is_number());
  EXPECT_TRUE(check.at("consistent").is_boolean());

  EXPECT_TRUE(j.at("tilt_prior_sigma_deg").is_null());
}

TEST_F(HandclaspCli, JsonDuplicatePointsAreIndexPairs) {
  std::vector<Pair> pairs =
      WithNoise(ExactPairs(RandomPoints(6, 12), kFloorWallR, kFloorWallT), 0.3, 12);
  pairs.push_back(pairs[2]);  // a double push
  const std::string path = WritePairs("dup.csv", pairs);
  const nlohmann::json j = RunJson({"solve", "--points", path, "--mount", "floor:wall", "--method",
                                    "optimal", "--format", "json"});
  const nlohmann::json& duplicates = j.at("diagnostics").at("duplicate_points");
  ASSERT_EQ(duplicates.size(), 1u) << duplicates;
  EXPECT_EQ(duplicates[0], nlohmann::json({2, 6}));
}

TEST_F(HandclaspCli, AutoPicksRobustOnlyWithRedundancy) {
  const Eigen::Matrix3d r = Rz(Deg(-123.4));
  const Eigen::Vector3d t(1800, 250, 40);
  const std::string many =
      WritePairs("ff12.csv", WithNoise(ExactPairs(RandomPoints(12, 13), r, t), 0.3, 13));
  const std::string few =
      WritePairs("ff4.csv", WithNoise(ExactPairs(RandomPoints(4, 14), r, t), 0.3, 14));
  nlohmann::json j =
      RunJson({"solve", "--points", many, "--mount", "floor:floor", "--format", "json"});
  EXPECT_EQ(j.value("estimator", ""), "robust");
  EXPECT_EQ(j.value("method_requested", ""), "auto");
  EXPECT_TRUE(j.at("robust").is_object());
  j = RunJson({"solve", "--points", few, "--mount", "floor:floor", "--format", "json"});
  EXPECT_EQ(j.value("estimator", ""), "optimal");
  EXPECT_EQ(j.value("method_requested", ""), "auto");
  EXPECT_TRUE(j.at("robust").is_null());
  EXPECT_TRUE(j.at("outliers").empty());
  // An explicit method is what runs, and is reported as requested.
  j = RunJson({"solve", "--points", many, "--mount", "floor:floor", "--method", "optimal",
               "--format", "json"});
  EXPECT_EQ(j.value("estimator", ""), "optimal");
  EXPECT_EQ(j.value("method_requested", ""), "optimal");
  // The table names the estimator that ran and what was requested.
  const RunResult table = Run({"solve", "--points", many, "--mount", "floor:floor"});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("robust (requested auto)"), std::string::npos) << table.out;
}

TEST_F(HandclaspCli, ShiftedPointIsReportedAsOutlier) {
  std::vector<Pair> pairs =
      WithNoise(ExactPairs(RandomPoints(12, 15), kFloorWallR, kFloorWallT), 0.2, 15);
  const int shifted = 4;
  pairs[shifted].b1_p.x() += 60.0;
  const std::string path = WritePairs("shifted.csv", pairs);
  const int shifted_line = shifted + 3;  // comment line, header, then the rows

  const RunResult r = Run({"solve", "--points", path, "--mount", "floor:wall", "--format", "json"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_TRUE(nlohmann::json::accept(r.out)) << r.out;  // nothing but JSON on stdout
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("estimator"), "robust");
  EXPECT_TRUE(Contains(j.at("outliers"), shifted)) << j["outliers"];
  EXPECT_TRUE(Contains(j.at("outlier_lines"), shifted_line)) << j["outlier_lines"];
  EXPECT_TRUE(AnyContains(j.at("warnings"), "outlier")) << j["warnings"];
  EXPECT_EQ(j.at("points_used").get<size_t>(), 12 - j["outliers"].size());
  bool found = false;
  for (const auto& entry : j.at("robust").at("outliers")) {
    if (entry.at("index") != shifted) continue;
    found = true;
    EXPECT_EQ(entry.at("line"), shifted_line);
    EXPECT_GT(entry.at("residual_mm").get<double>(), 30.0);
    EXPECT_GT(entry.at("ratio_to_scale").get<double>(),
              j["robust"]["threshold_mm"].get<double>() / j["robust"]["scale_mm"].get<double>());
  }
  EXPECT_TRUE(found) << j["robust"];
  // The fit without the shifted point is close to the truth.
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(j["translation_mm"][i].get<double>(), kFloorWallT[i], 3.0);
  }

  // The table marks the row and prints the warning.
  const RunResult table = Run({"solve", "--points", path, "--mount", "floor:wall"});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  std::istringstream lines(table.out);
  std::string line;
  bool marked = false, warned = false;
  while (std::getline(lines, line)) {
    int index = 0, file_line = 0;
    double residual = 0;
    char outlier[8] = {};
    if (std::sscanf(line.c_str(), "%d %d %lf %7s", &index, &file_line, &residual, outlier) == 4 &&
        index == shifted + 1) {
      EXPECT_EQ(file_line, shifted_line);
      EXPECT_STREQ(outlier, "yes") << line;
      marked = true;
    }
    if (line.rfind("warning: ", 0) == 0 && line.find("outlier") != std::string::npos) {
      warned = true;
    }
  }
  EXPECT_TRUE(marked) << table.out;
  EXPECT_TRUE(warned) << table.out;
}

TEST_F(HandclaspCli, SigmaMmGivesAPrioriIntervals) {
  const std::string path = WritePairs(
      "fw.csv", WithNoise(ExactPairs(RandomPoints(8, 16), kFloorWallR, kFloorWallT), 0.3, 16));
  const nlohmann::json from_residuals = RunJson({"solve", "--points", path, "--mount", "floor:wall",
                                                 "--method", "optimal", "--format", "json"});
  EXPECT_EQ(from_residuals.at("uncertainty").at("source"), "residuals");
  EXPECT_TRUE(from_residuals["uncertainty"].at("dof").is_number());

  const nlohmann::json a_priori =
      RunJson({"solve", "--points", path, "--mount", "floor:wall", "--method", "optimal",
               "--sigma-mm", "0.5", "--format", "json"});
  const nlohmann::json& u = a_priori.at("uncertainty");
  EXPECT_EQ(u.at("source"), "a-priori sigma");
  EXPECT_TRUE(u.at("dof").is_null()) << u;
  // s = sqrt(2) sigma: the tool-tip errors of both robots.
  EXPECT_NEAR(u.at("residual_sigma_mm").get<double>(), 0.5 * std::sqrt(2.0), 1e-12);
  ExpectVector3OfNumbers(a_priori.at("translation_ci95_mm"), "translation_ci95_mm");
  EXPECT_TRUE(a_priori.at("rotation_ci95_deg").is_number());
  EXPECT_NE(a_priori["translation_ci95_mm"], from_residuals.at("translation_ci95_mm"));

  for (const char* bad : {"-1", "0", "nan", "inf"}) {
    SCOPED_TRACE(bad);
    const RunResult r =
        Run({"solve", "--points", path, "--mount", "floor:wall", "--sigma-mm", bad});
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_TRUE(r.out.empty()) << r.out;
    EXPECT_EQ(r.err.rfind("handclasp: error: ", 0), 0u) << r.err;
  }
  const RunResult r = Run({"solve", "--points", path, "--mount", "floor:wall", "--sigma-mm", "-1"});
  EXPECT_NE(r.err.find("--sigma-mm"), std::string::npos) << r.err;
}

TEST_F(HandclaspCli, TiltSigmaMakesTheTiltASoftPrior) {
  const std::string path = WritePairs(
      "fw.csv", WithNoise(ExactPairs(RandomPoints(10, 17), kFloorWallR, kFloorWallT), 0.3, 17));
  const nlohmann::json j = RunJson({"solve", "--points", path, "--mount", "floor:wall",
                                    "--tilt-sigma-deg", "0.2", "--format", "json"});
  ASSERT_TRUE(j.at("tilt_prior_sigma_deg").is_number()) << j;
  EXPECT_DOUBLE_EQ(j["tilt_prior_sigma_deg"].get<double>(), 0.2);
  EXPECT_NEAR(j.at("euler_zyz_deg")[1].get<double>(), 90.0, 0.5);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(j["translation_mm"][i].get<double>(), kFloorWallT[i], 3.0);
  }
  const nlohmann::json hard =
      RunJson({"solve", "--points", path, "--mount", "floor:wall", "--format", "json"});
  EXPECT_TRUE(hard.at("tilt_prior_sigma_deg").is_null());

  EXPECT_EQ(Run({"solve", "--points", path, "--mount", "floor:wall", "--tilt-sigma-deg", "-0.2"})
                .exit_code,
            2);
  const RunResult paper = Run({"solve", "--points", path, "--mount", "floor:wall", "--method",
                               "paper", "--tilt-sigma-deg", "0.2"});
  EXPECT_EQ(paper.exit_code, 2);
  EXPECT_NE(paper.err.find("--tilt-sigma-deg"), std::string::npos) << paper.err;
}

TEST_F(HandclaspCli, TiltedRobotFailsTheFloorFloorInstallationCheck) {
  // Robot 2 stands 3 deg off vertical, but the mounts say floor:floor.
  const Eigen::Matrix3d r = Rz(Deg(40)) * Ry(Deg(3)) * Rz(Deg(10));
  const Eigen::Vector3d t(1800, 250, 40);
  const std::string path =
      WritePairs("tilted.csv", WithNoise(ExactPairs(RandomPoints(10, 18), r, t), 0.2, 18));
  for (const char* method : {"optimal", "auto"}) {
    SCOPED_TRACE(method);
    const nlohmann::json j = RunJson({"solve", "--points", path, "--mount", "floor:floor",
                                      "--method", method, "--format", "json"});
    const nlohmann::json& check = j.at("diagnostics").at("installation_check");
    ASSERT_TRUE(check.is_object()) << j["diagnostics"];
    EXPECT_EQ(check.at("consistent"), false) << check;
    EXPECT_DOUBLE_EQ(check.at("declared_tilt_deg").get<double>(), 0.0);
    EXPECT_NEAR(check.at("estimated_tilt_deg").get<double>(), 3.0, 0.5);
    EXPECT_TRUE(AnyContains(j.at("warnings"), "installation") ||
                AnyContains(j.at("warnings"), "mount"))
        << j["warnings"];
  }
  const RunResult table =
      Run({"solve", "--points", path, "--mount", "floor:floor", "--method", "optimal"});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("installation check"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("INCONSISTENT"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("\nwarning: "), std::string::npos) << table.out;
}

TEST_F(HandclaspCli, ExactDataHasNearZeroIntervals) {
  const std::string path = WritePoints("fw.csv", RandomPoints(12, 19), kFloorWallR, kFloorWallT);
  const nlohmann::json j = RunJson({"solve", "--points", path, "--mount", "floor:wall", "--method",
                                    "optimal", "--format", "json"});
  ExpectPose(j, kFloorWallR, kFloorWallT);
  ExpectVector3OfNumbers(j.at("translation_ci95_mm"), "translation_ci95_mm");
  for (const auto& half_width : j["translation_ci95_mm"]) {
    EXPECT_LT(half_width.get<double>(), 1e-6);
  }
  ASSERT_TRUE(j.at("rotation_ci95_deg").is_number());
  EXPECT_LT(j["rotation_ci95_deg"].get<double>(), 1e-6);

  // The table carries the interval rows.
  const RunResult table =
      Run({"solve", "--points", path, "--mount", "floor:wall", "--method", "optimal"});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("translation 95% +- (mm)   x 0.000   y 0.000   z 0.000"),
            std::string::npos)
      << table.out;
  EXPECT_NE(table.out.find("rotation 95% bound (deg)  0.0000"), std::string::npos) << table.out;
}

TEST_F(HandclaspCli, AdviseSuggestsPointsInsideTheWorkspace) {
  const std::string path = WritePairs(
      "fw.csv", WithNoise(ExactPairs(RandomPoints(8, 20), kFloorWallR, kFloorWallT), 0.3, 20));
  const nlohmann::json solved =
      RunJson({"solve", "--points", path, "--mount", "floor:wall", "--format", "json"});
  ASSERT_TRUE(solved.contains("rotation"));
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
  for (int i = 0; i < 3; ++i) {
    t[i] = solved["translation_mm"][i].get<double>();
    for (int k = 0; k < 3; ++k) r(i, k) = solved["rotation"][i][k].get<double>();
  }

  const nlohmann::json j = RunJson(
      {"advise", "--points", path, "--mount", "floor:wall", "--count", "2", "--format", "json"});
  EXPECT_EQ(j.value("model", ""), "floor:wall");
  EXPECT_EQ(j.value("estimator", ""), solved.value("estimator", "?"));
  const nlohmann::json& ws = j.at("workspace");
  ExpectVector3OfNumbers(ws.at("min_mm"), "min_mm");
  ExpectVector3OfNumbers(ws.at("max_mm"), "max_mm");
  const nlohmann::json& suggestions = j.at("suggestions");
  ASSERT_TRUE(suggestions.is_array());
  ASSERT_EQ(suggestions.size(), 2u);
  for (const auto& s : suggestions) {
    ExpectVector3OfNumbers(s.at("b1_p_mm"), "b1_p_mm");
    ExpectVector3OfNumbers(s.at("b2_p_mm"), "b2_p_mm");
    Eigen::Vector3d b1, b2;
    for (int i = 0; i < 3; ++i) {
      b1[i] = s["b1_p_mm"][i].get<double>();
      b2[i] = s["b2_p_mm"][i].get<double>();
      EXPECT_GE(b1[i], ws["min_mm"][i].get<double>() - 1e-9) << s;
      EXPECT_LE(b1[i], ws["max_mm"][i].get<double>() + 1e-9) << s;
    }
    // Robot 2's position is robot 1's through the current estimate.
    EXPECT_LT((r * b2 + t - b1).norm(), 1e-6) << s;
  }
  for (const char* key : {"current", "predicted"}) {
    SCOPED_TRACE(key);
    ExpectVector3OfNumbers(j.at(key).at("translation_ci95_mm"), "translation_ci95_mm");
    ASSERT_TRUE(j[key].at("rotation_ci95_deg").is_number());
  }
  EXPECT_LT(j["predicted"]["rotation_ci95_deg"].get<double>(),
            j["current"]["rotation_ci95_deg"].get<double>());
  EXPECT_EQ(j["current"]["rotation_ci95_deg"], solved.at("rotation_ci95_deg"));

  // A given workspace is used and echoed.
  const nlohmann::json boxed =
      RunJson({"advise", "--points", path, "--mount", "floor:wall", "--count", "3", "--workspace",
               "400,900,-300,300,500,1000", "--format", "json"});
  ASSERT_EQ(boxed.at("suggestions").size(), 3u);
  EXPECT_EQ(boxed.at("workspace").at("min_mm"), nlohmann::json({400.0, -300.0, 500.0}));
  EXPECT_EQ(boxed["workspace"].at("max_mm"), nlohmann::json({900.0, 300.0, 1000.0}));
  for (const auto& s : boxed["suggestions"]) {
    EXPECT_GE(s["b1_p_mm"][0].get<double>(), 400.0);
    EXPECT_LE(s["b1_p_mm"][0].get<double>(), 900.0);
    EXPECT_GE(s["b1_p_mm"][1].get<double>(), -300.0);
    EXPECT_LE(s["b1_p_mm"][1].get<double>(), 300.0);
    EXPECT_GE(s["b1_p_mm"][2].get<double>(), 500.0);
    EXPECT_LE(s["b1_p_mm"][2].get<double>(), 1000.0);
  }

  // The table prints the workspace, the suggestions and both intervals.
  const RunResult table =
      Run({"advise", "--points", path, "--mount", "floor:wall", "--count", "2"});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("workspace (mm)"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("b1_x"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("b2_x"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("current"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("after +2"), std::string::npos) << table.out;
}

TEST_F(HandclaspCli, AdviseRejectsBadFlags) {
  const std::string path = WritePairs(
      "fw.csv", WithNoise(ExactPairs(RandomPoints(8, 21), kFloorWallR, kFloorWallT), 0.3, 21));
  struct Case {
    std::vector<std::string> extra;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--workspace", "1,2,3"}, "--workspace 1,2,3: expected 6 numbers"},
      {{"--workspace", "1,2,3,4,5,6,7"}, "expected 6 numbers"},
      {{"--workspace", "0,100,0,100,0,abc"}, "zmax \"abc\" is not a finite number"},
      {{"--workspace", "0,100,0,nan,0,100"}, "ymax \"nan\" is not a finite number"},
      {{"--workspace", "500,100,0,100,0,100"}, "xmin 500 is greater than xmax 100"},
      {{"--count", "0"}, "--count must be between 1 and 50"},
      {{"--count", "51"}, "--count must be between 1 and 50"},
      {{"--sigma-mm", "-1"}, "--sigma-mm"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"advise", "--points", path, "--mount", "floor:wall"};
    args.insert(args.end(), c.extra.begin(), c.extra.end());
    SCOPED_TRACE(c.extra.back());
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_TRUE(r.out.empty()) << r.out;
    EXPECT_EQ(r.err.rfind("handclasp: error: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
  }
  // Core failures map like solve: too few points is a failed precondition.
  const std::string one = WriteFile("one.csv", "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n1,2,3,4,5,6\n");
  EXPECT_EQ(Run({"advise", "--points", one, "--mount", "floor:floor"}).exit_code, 3);
  EXPECT_EQ(Run({"advise", "--mount", "floor:floor"}).exit_code, 2);
}

}  // namespace
