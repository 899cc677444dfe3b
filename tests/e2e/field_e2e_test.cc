// End-to-end tests of the field-workflow commands of `handclasp` (export,
// controller-pose input, recalibrate; client/cli/field_commands.h): the real
// handclaspd on a loopback port with a fresh database, driven by the real
// `handclasp` binary, checking JSON, exit statuses and stored state.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/conventions.h"
#include "tests/e2e/server_process.h"

#ifndef HANDCLASP_CLI_PATH
#error "HANDCLASP_CLI_PATH must name the handclasp binary"
#endif
#ifndef HANDCLASP_EXAMPLE_CSV
#error "HANDCLASP_EXAMPLE_CSV must name deploy/examples/floor_wall_12.csv"
#endif

namespace handclasp {
namespace {

using nlohmann::json;
using testing::ServerProcess;

constexpr const char* kExample = HANDCLASP_EXAMPLE_CSV;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

// Runs `handclasp ARGS...` to completion (killed after 60 s), stdout and
// stderr through files of `dir`.
RunResult RunCli(const std::string& dir, const std::vector<std::string>& args) {
  static int counter = 0;
  const std::string stem = dir + "/field" + std::to_string(++counter);
  const std::string out_path = stem + ".out", err_path = stem + ".err";
  const pid_t pid = fork();
  if (pid == 0) {
    const int out = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (out < 0 || err < 0) _exit(127);
    dup2(out, STDOUT_FILENO);
    dup2(err, STDERR_FILENO);
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(HANDCLASP_CLI_PATH));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(HANDCLASP_CLI_PATH, argv.data());
    _exit(127);
  }
  RunResult result;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  int status = 0;
  while (true) {
    if (waitpid(pid, &status, WNOHANG) == pid) {
      result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      break;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  result.out = ReadAll(out_path);
  result.err = ReadAll(err_path);
  return result;
}

Eigen::Matrix3d RotationOf(const json& calibration) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) r(i, k) = calibration["rotation"][i][k].get<double>();
  }
  return r;
}

Eigen::Vector3d TranslationOf(const json& calibration) {
  const json& t = calibration["translation_mm"];
  return {t[0].get<double>(), t[1].get<double>(), t[2].get<double>()};
}

class FieldE2e : public ::testing::Test {
 protected:
  void SetUp() override {
    setenv("HANDCLASP_ACTOR", "field-e2e", 1);
    unsetenv("HANDCLASP_SERVER");
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    server_ = std::make_unique<ServerProcess>(dir_, dir_ + "/handclasp.db");
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing());
  }
  void TearDown() override {
    if (server_ && server_->running()) {
      EXPECT_EQ(server_->Terminate(), 0);
    }
    server_.reset();
    testing::RemoveDir(dir_);
  }

  // handclasp --server S --format FORMAT ARGS...
  RunResult Cli(const std::vector<std::string>& args, const std::string& format = "json") {
    std::vector<std::string> all = {"--server", server_->target(), "--format", format};
    all.insert(all.end(), args.begin(), args.end());
    return RunCli(dir_, all);
  }
  // Runs and parses stdout as JSON, expecting exit 0.
  json Json(const std::vector<std::string>& args) {
    const RunResult r = Cli(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    json j = json::parse(r.out, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << r.out;
    return j;
  }
  // Creates cell `cell` (floor:wall, optional tool offsets) with an open
  // session; the session id.
  std::string CellWithSession(const std::string& cell = "c1",
                              const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"cell",     "create", "--cell",   cell,
                                     "--mount1", "floor",  "--mount2", "wall"};
    args.insert(args.end(), extra.begin(), extra.end());
    EXPECT_EQ(Json(args).value("name", ""), "cells/" + cell);
    return Json({"session", "open", "--cell", cell}).value("session", "");
  }
  std::string WriteFile(const std::string& name, const std::string& text) {
    const std::string path = dir_ + "/" + name;
    std::ofstream(path) << text;
    return path;
  }

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
};

// ---------------------------------------------------------------------------
// export

TEST_F(FieldE2e, ExportRoundTripsThroughEveryConvention) {
  const std::string sid = CellWithSession();
  ASSERT_FALSE(sid.empty());
  Json({"point", "import", "--cell", "c1", "--session", sid, kExample});
  const json v1 = Json({"solve", "--cell", "c1", "--session", sid, "--method", "optimal"});
  ASSERT_EQ(v1["version"], 1);
  Json({"activate", "--cell", "c1", "--version", "1", "--reason", "first"});
  const Eigen::Matrix3d r = RotationOf(v1);
  const Eigen::Vector3d t = TranslationOf(v1);

  const std::vector<std::pair<std::string, std::vector<std::string>>> conventions = {
      {"abb", {"X", "Y", "Z", "q1", "q2", "q3", "q4"}},
      {"kuka", {"X", "Y", "Z", "A", "B", "C"}},
      {"fanuc", {"X", "Y", "Z", "W", "P", "R"}},
      {"yaskawa", {"X", "Y", "Z", "Rx", "Ry", "Rz"}},
      {"zyz", {"X", "Y", "Z", "phi", "theta", "psi"}}};
  for (const auto& [name, names] : conventions) {
    for (const std::vector<std::string>& which :
         {std::vector<std::string>{"--version", "1"}, std::vector<std::string>{"--active"}}) {
      std::vector<std::string> args = {"export", "--cell", "c1", "--convention", name};
      args.insert(args.end(), which.begin(), which.end());
      const json e = Json(args);
      SCOPED_TRACE(name + " " + which[0]);
      EXPECT_EQ(e["convention"], name);
      EXPECT_EQ(e["version"], 1);
      EXPECT_EQ(e["names"].get<std::vector<std::string>>(), names);
      const auto values = e["values"].get<std::vector<double>>();
      ASSERT_EQ(values.size(), names.size());
      auto convention = ParseConvention(name);
      ASSERT_TRUE(convention.ok());
      auto pose = PoseFromController(*convention, values);
      ASSERT_TRUE(pose.ok()) << pose.status().message();
      EXPECT_LT((pose->rotation - r).cwiseAbs().maxCoeff(), 1e-9);
      EXPECT_LT((pose->position_mm - t).cwiseAbs().maxCoeff(), 1e-9);
    }
  }

  // The table lists the controller's names, mm and degrees.
  const RunResult table =
      Cli({"export", "--cell", "c1", "--active", "--convention", "kuka"}, "table");
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("KUKA BASE"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("deg"), std::string::npos) << table.out;
  char x[32];
  std::snprintf(x, sizeof(x), "%.3f", t.x());
  EXPECT_NE(table.out.find(x), std::string::npos) << table.out;
}

TEST_F(FieldE2e, ExportErrors) {
  const std::string sid = CellWithSession();
  Json({"point", "import", "--cell", "c1", "--session", sid, kExample});
  Json({"solve", "--cell", "c1", "--session", sid});
  // No active calibration yet.
  EXPECT_EQ(Cli({"export", "--cell", "c1", "--active", "--convention", "abb"}).exit_code, 4);
  EXPECT_EQ(Cli({"export", "--cell", "c1", "--version", "7", "--convention", "abb"}).exit_code, 4);
  const RunResult bad =
      Cli({"export", "--cell", "c1", "--version", "1", "--convention", "stäubli"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("convention"), std::string::npos) << bad.err;
  EXPECT_EQ(Cli({"export", "--cell", "c1", "--convention", "abb"}).exit_code, 2);
  EXPECT_EQ(Cli({"export", "--cell", "c1", "--version", "1", "--active", "--convention", "abb"})
                .exit_code,
            2);
  EXPECT_EQ(Cli({"export", "--cell", "c1", "--version", "1"}).exit_code, 2);  // no --convention
}

// ---------------------------------------------------------------------------
// Controller poses instead of bare points.

Eigen::Vector3d Xyz(const json& v) {
  return {v["x"].get<double>(), v["y"].get<double>(), v["z"].get<double>()};
}

std::string Join(const std::vector<double>& values) {
  std::string text;
  for (double v : values) {
    char buffer[40];
    std::snprintf(buffer, sizeof(buffer), "%.17g", v);
    text += (text.empty() ? "" : ",") + std::string(buffer);
  }
  return text;
}

// One pose per convention, in the controller's own values.
const std::vector<std::pair<std::string, std::vector<double>>>& SamplePoses() {
  static const std::vector<std::pair<std::string, std::vector<double>>> poses = {
      {"abb", {812.5, -40.25, 630, 0.5, 0.5, -0.5, 0.5}},
      {"kuka", {812.5, -40.25, 630, 30, -20, 170}},
      {"fanuc", {812.5, -40.25, 630, 170, -20, 30}},
      {"yaskawa", {812.5, -40.25, 630, -175, 15, 95}},
      {"zyz", {812.5, -40.25, 630, 40, 120, -60}}};
  return poses;
}

TEST(FieldOffline, PointConvertAppliesTheToolOffsetInEveryConvention) {
  const std::string dir = testing::MakeTempDir();
  // KUKA A = 90: the flange x axis is the base y axis, so a tool 10 mm along
  // the flange x moves the point 10 mm along the base y.
  RunResult r = RunCli(dir, {"--format", "json", "point", "convert", "--pose1",
                             "100,200,300,90,0,0", "--convention1", "kuka", "--tool1", "10,0,0"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json j = json::parse(r.out);
  EXPECT_NEAR(j["p1_mm"][0].get<double>(), 100, 1e-12);
  EXPECT_NEAR(j["p1_mm"][1].get<double>(), 210, 1e-12);
  EXPECT_NEAR(j["p1_mm"][2].get<double>(), 300, 1e-12);
  // Without a tool the point is the flange position.
  r = RunCli(dir, {"--format", "json", "point", "convert", "--pose2", "100,200,300,90,0,0",
                   "--convention2", "kuka"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NEAR(json::parse(r.out)["p2_mm"][1].get<double>(), 200, 1e-12);

  const Eigen::Vector3d tool(15, -25, 150);
  for (const auto& [name, values] : SamplePoses()) {
    SCOPED_TRACE(name);
    r = RunCli(dir, {"--format", "json", "point", "convert", "--pose1", Join(values),
                     "--convention1", name, "--tool1", "15,-25,150"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    j = json::parse(r.out);
    auto pose = PoseFromController(*ParseConvention(name), values);
    ASSERT_TRUE(pose.ok());
    const Eigen::Vector3d want = TipPoint(*pose, tool);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(j["p1_mm"][a].get<double>(), want[a], 1e-9);
    // The tool moves the point by R * tool, |R * tool| = |tool|.
    const Eigen::Vector3d moved(j["p1_mm"][0].get<double>() - values[0],
                                j["p1_mm"][1].get<double>() - values[1],
                                j["p1_mm"][2].get<double>() - values[2]);
    EXPECT_NEAR(moved.norm(), tool.norm(), 1e-9);

    // One value too few or too many: exit 2, naming the count.
    std::vector<double> shorter(values.begin(), values.end() - 1);
    std::vector<double> longer = values;
    longer.push_back(1);
    for (const auto& wrong : {shorter, longer}) {
      r = RunCli(dir, {"point", "convert", "--pose1", Join(wrong), "--convention1", name});
      EXPECT_EQ(r.exit_code, 2) << r.out;
      EXPECT_NE(r.err.find("values, got " + std::to_string(wrong.size())), std::string::npos)
          << r.err;
    }
  }
  EXPECT_EQ(RunCli(dir, {"point", "convert", "--pose1", "1,2,3,0,0,0"}).exit_code, 2);
  EXPECT_EQ(RunCli(dir, {"point", "convert", "--pose1", "1,2,3,0,0,0", "--convention1", "staubli"})
                .exit_code,
            2);
  EXPECT_EQ(RunCli(dir, {"point", "convert", "--pose1", "1,2,3,0,0,0", "--convention1", "kuka",
                         "--tool1", "1,2"})
                .exit_code,
            2);
  EXPECT_EQ(RunCli(dir, {"point", "convert", "--pose1", "1,2,3,0,0,x", "--convention1", "kuka"})
                .exit_code,
            2);
  // ABB quaternion that is not unit (a typo).
  EXPECT_EQ(RunCli(dir, {"point", "convert", "--pose1", "1,2,3,0.9,0,0,0", "--convention1", "abb"})
                .exit_code,
            2);
  testing::RemoveDir(dir);
}

TEST_F(FieldE2e, PointAddWithPosesStoresTheTipAndTheRawPose) {
  // Robot 1's tool offset is the cell's (inherited by the session).
  const std::string sid = CellWithSession("c1", {"--tool1", "0,0,150", "--tool2", "0,0,100"});
  ASSERT_FALSE(sid.empty());
  for (const auto& [name, values] : SamplePoses()) {
    SCOPED_TRACE(name);
    const json added = Json({"point", "add", "--cell", "c1", "--session", sid, "--pose1",
                             Join(values), "--convention1", name, "--p2", "1,2,3"});
    auto pose = PoseFromController(*ParseConvention(name), values);
    ASSERT_TRUE(pose.ok());
    // No --tool1: the session's (0, 0, 150).
    const Eigen::Vector3d want = TipPoint(*pose, Eigen::Vector3d(0, 0, 150));
    EXPECT_LT((Xyz(added["b1_p_mm"]) - want).cwiseAbs().maxCoeff(), 1e-9) << added.dump();
    EXPECT_LT((Xyz(added["b2_p_mm"]) - Eigen::Vector3d(1, 2, 3)).cwiseAbs().maxCoeff(), 1e-12);
  }
  // An explicit --tool overrides the session's; both robots as poses.
  const json both = Json({"point", "add", "--cell", "c1", "--session", sid, "--pose1",
                          "100,200,300,90,0,0", "--convention1", "kuka", "--tool1", "10,0,0",
                          "--pose2", "400,500,600,0.5,0.5,0.5,0.5", "--convention2", "abb"});
  EXPECT_LT((Xyz(both["b1_p_mm"]) - Eigen::Vector3d(100, 210, 300)).cwiseAbs().maxCoeff(), 1e-9);
  // ABB q = (0.5, 0.5, 0.5, 0.5): R maps z to x, so the session's tool2 (0, 0, 100) adds 100 to x.
  EXPECT_LT((Xyz(both["b2_p_mm"]) - Eigen::Vector3d(500, 500, 600)).cwiseAbs().maxCoeff(), 1e-9)
      << both.dump();

  // Read back from the server: the tip and the raw flange poses are stored.
  const json list = Json({"point", "list", "--cell", "c1", "--session", sid});
  ASSERT_EQ(list["points"].size(), SamplePoses().size() + 1);
  const json& last = list["points"].back();
  EXPECT_LT((Xyz(last["b1_p_mm"]) - Eigen::Vector3d(100, 210, 300)).cwiseAbs().maxCoeff(), 1e-9);
  ASSERT_TRUE(last.contains("robot1_pose")) << last.dump();
  EXPECT_LT((Xyz(last["robot1_pose"]["position_mm"]) - Eigen::Vector3d(100, 200, 300))
                .cwiseAbs()
                .maxCoeff(),
            1e-9);
  const json& q1 = last["robot1_pose"]["orientation_wxyz"];  // Rz(90)
  EXPECT_NEAR(q1["w"].get<double>(), std::sqrt(0.5), 1e-9);
  EXPECT_NEAR(q1["z"].get<double>(), std::sqrt(0.5), 1e-9);
  const json& q2 = last["robot2_pose"]["orientation_wxyz"];
  for (const char* c : {"w", "x", "y", "z"}) EXPECT_NEAR(q2[c].get<double>(), 0.5, 1e-9);
  // A bare --p point has no raw pose.
  EXPECT_TRUE(!list["points"][0].contains("robot2_pose") ||
              list["points"][0]["robot2_pose"].is_null())
      << list["points"][0].dump();

  // Errors: exit 2 and nothing stored.
  const std::vector<std::vector<std::string>> bad = {
      {"--pose1", "1,2,3,0,0,0,1", "--convention1", "kuka", "--p2", "1,2,3"},  // 7 values
      {"--pose1", "1,2,3,1,0,0", "--convention1", "abb", "--p2", "1,2,3"},     // 6 values
      {"--pose1", "1,2,3,0,0,0", "--p2", "1,2,3"},                             // no convention
      {"--pose1", "1,2,3,0,0,0", "--convention1", "kuka", "--p1", "1,2,3", "--p2", "1,2,3"},
      {"--p1", "1,2,3"},                                            // no robot 2
      {"--p1", "1,2,3", "--p2", "1,2,3", "--convention2", "kuka"},  // convention only
  };
  for (const auto& flags : bad) {
    std::vector<std::string> args = {"point", "add", "--cell", "c1", "--session", sid};
    args.insert(args.end(), flags.begin(), flags.end());
    const RunResult r = Cli(args);
    EXPECT_EQ(r.exit_code, 2) << flags[0] << " " << flags[1] << ": " << r.err;
  }
  EXPECT_EQ(Json({"point", "list", "--cell", "c1", "--session", sid})["points"].size(),
            SamplePoses().size() + 1);
}

// The example file with robot 1 given as KUKA flange poses (with a per-row
// tool offset) and robot 2 as ABB flange poses (with the session's tool):
// importing it gives the same points, hence the same calibration.
TEST_F(FieldE2e, PointImportWithPoseColumnsGivesTheSameCalibration) {
  const std::string sid = CellWithSession("c1", {"--tool2", "0,0,120"});
  const std::string plain_sid = Json({"session", "open", "--cell", "c1"}).value("session", "");
  ASSERT_FALSE(plain_sid.empty());

  std::ifstream in(kExample);
  std::string line;
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#' || line.rfind("point", 0) == 0) continue;
    std::vector<double> row;
    std::stringstream fields(line);
    std::string field;
    while (std::getline(fields, field, ',')) row.push_back(std::stod(field));
    ASSERT_EQ(row.size(), 7u);
    rows.push_back(row);
  }
  ASSERT_EQ(rows.size(), 12u);
  std::string csv =
      "# robot 1: KUKA flange poses with tool1_*; robot 2: ABB flange poses, session tool\n"
      "point,pose1_x,pose1_y,pose1_z,pose1_a,pose1_b,pose1_c,convention1,tool1_x,tool1_y,"
      "tool1_z,pose2_x,pose2_y,pose2_z,pose2_q1,pose2_q2,pose2_q3,pose2_q4,convention2\n";
  for (size_t i = 0; i < rows.size(); ++i) {
    const double s = static_cast<double>(i);
    const std::vector<double> kuka = {0, 0, 0, 10 * s - 50, 5 * s - 30, 180 - 7 * s};
    Pose r1 = *PoseFromController(Convention::kKuka, kuka);
    const Eigen::Vector3d tool1(5 + s, -3, 140 + s);
    const Eigen::Vector3d p1(rows[i][1], rows[i][2], rows[i][3]);
    const Eigen::Vector3d flange1 = p1 - r1.rotation * tool1;
    Eigen::Vector4d q(1 + 0.1 * s, 0.3, -0.2 * s, 0.5);
    q.normalize();
    const Pose r2 = *PoseFromController(Convention::kAbb, {0, 0, 0, q[0], q[1], q[2], q[3]});
    const Eigen::Vector3d p2(rows[i][4], rows[i][5], rows[i][6]);
    const Eigen::Vector3d flange2 = p2 - r2.rotation * Eigen::Vector3d(0, 0, 120);
    csv += std::to_string(i + 1) + "," +
           Join({flange1.x(), flange1.y(), flange1.z(), kuka[3], kuka[4], kuka[5]}) + ",kuka," +
           Join({tool1.x(), tool1.y(), tool1.z(), flange2.x(), flange2.y(), flange2.z(), q[0], q[1],
                 q[2], q[3]}) +
           ",abb\n";
  }
  const std::string path = WriteFile("poses.csv", csv);
  const json imported = Json({"point", "import", "--cell", "c1", "--session", sid, path});
  EXPECT_EQ(imported["new_points"], 12);
  ASSERT_EQ(imported["points"].size(), 12u);
  for (size_t i = 0; i < rows.size(); ++i) {
    const json& p = imported["points"][i];
    EXPECT_LT((Xyz(p["b1_p_mm"]) - Eigen::Vector3d(rows[i][1], rows[i][2], rows[i][3]))
                  .cwiseAbs()
                  .maxCoeff(),
              1e-9);
    EXPECT_LT((Xyz(p["b2_p_mm"]) - Eigen::Vector3d(rows[i][4], rows[i][5], rows[i][6]))
                  .cwiseAbs()
                  .maxCoeff(),
              1e-9);
  }
  const json listed = Json({"point", "list", "--cell", "c1", "--session", sid});
  ASSERT_EQ(listed["points"].size(), 12u);
  EXPECT_TRUE(listed["points"][3].contains("robot1_pose"));
  EXPECT_TRUE(listed["points"][3].contains("robot2_pose"));

  Json({"point", "import", "--cell", "c1", "--session", plain_sid, kExample});
  const json from_poses = Json({"solve", "--cell", "c1", "--session", sid, "--method", "optimal"});
  const json from_points =
      Json({"solve", "--cell", "c1", "--session", plain_sid, "--method", "optimal"});
  EXPECT_LT((RotationOf(from_poses) - RotationOf(from_points)).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((TranslationOf(from_poses) - TranslationOf(from_points)).cwiseAbs().maxCoeff(), 1e-6);

  // A file-wide --convention1 replaces the column; a wrong column set is exit 2.
  const std::string fanuc =
      WriteFile("fanuc.csv",
                "pose1_x,pose1_y,pose1_z,pose1_w,pose1_p,pose1_r,p2_x,p2_y,p2_z\n"
                "100,200,300,0,0,90,1,2,3\n");
  const std::string fanuc_sid = Json({"session", "open", "--cell", "c1"}).value("session", "");
  const json f = Json({"point", "import", "--cell", "c1", "--session", fanuc_sid, fanuc,
                       "--convention1", "fanuc", "--tool1", "10,0,0"});
  EXPECT_LT((Xyz(f["points"][0]["b1_p_mm"]) - Eigen::Vector3d(100, 210, 300)).cwiseAbs().maxCoeff(),
            1e-9);
  const RunResult kuka_columns_missing = Cli(
      {"point", "import", "--cell", "c1", "--session", fanuc_sid, fanuc, "--convention1", "kuka"});
  EXPECT_EQ(kuka_columns_missing.exit_code, 2);
  EXPECT_NE(kuka_columns_missing.err.find("pose1_a"), std::string::npos)
      << kuka_columns_missing.err;
  EXPECT_EQ(Cli({"point", "import", "--cell", "c1", "--session", fanuc_sid, fanuc}).exit_code, 2);
  const std::string both =
      WriteFile("both.csv",
                "p1_x,p1_y,p1_z,pose1_x,pose1_y,pose1_z,pose1_a,pose1_b,pose1_c,p2_x,p2_y,p2_z\n"
                "1,2,3,1,2,3,0,0,0,1,2,3\n");
  EXPECT_EQ(Cli({"point", "import", "--cell", "c1", "--session", fanuc_sid, both, "--convention1",
                 "kuka"})
                .exit_code,
            2);
  EXPECT_EQ(Json({"point", "list", "--cell", "c1", "--session", fanuc_sid})["points"].size(), 1u);
}

}  // namespace
}  // namespace handclasp
