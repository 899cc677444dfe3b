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
#include <Eigen/Geometry>
#include <algorithm>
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
#include "tests/e2e/cli_process.h"
#include "tests/e2e/server_fixture.h"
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
using testing::ReadAll;
using testing::RunResult;
using testing::ServerProcess;

constexpr const char* kExample = HANDCLASP_EXAMPLE_CSV;

// Runs `handclasp ARGS...` to completion, stdout and stderr through files of `dir`.
RunResult RunCli(const std::string& dir, const std::vector<std::string>& args) {
  return testing::CliProcess(dir, args).Wait(std::chrono::seconds(60));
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

class FieldE2e : public testing::ServerFixture {
 protected:
  FieldE2e() : ServerFixture("field-e2e") {}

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
    std::string path = dir_ + "/" + name;
    std::ofstream(path) << text;
    return path;
  }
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

  // The same pose file again is a replay; with the orientation corrected (the
  // tip unchanged, no tool) it is a new import that stores the new pose.
  const std::string zero_tool =
      WriteFile("zero.csv",
                "pose1_x,pose1_y,pose1_z,pose1_w,pose1_p,pose1_r,p2_x,p2_y,p2_z\n"
                "100,200,300,0,0,90,1,2,3\n");
  const std::vector<std::string> import_zero = {"point",     "import",  "--cell",  "c1",
                                                "--session", fanuc_sid, zero_tool, "--convention1",
                                                "fanuc",     "--tool1", "0,0,0"};
  EXPECT_EQ(Json(import_zero)["new_points"], 1);
  EXPECT_EQ(Json(import_zero)["replayed"], true);
  WriteFile("zero.csv",
            "pose1_x,pose1_y,pose1_z,pose1_w,pose1_p,pose1_r,p2_x,p2_y,p2_z\n"
            "100,200,300,0,0,-90,1,2,3\n");
  EXPECT_EQ(Json(import_zero)["new_points"], 1);
  EXPECT_EQ(Json({"point", "list", "--cell", "c1", "--session", fanuc_sid})["points"].size(), 3u);
}

// ---------------------------------------------------------------------------
// recalibrate

// The example file with every robot-1 coordinate shifted by `shift` mm: the
// solve's translation moves by `shift`, the rotation and residuals stay.
std::string ShiftedExample(const std::string& path, const Eigen::Vector3d& shift) {
  std::ifstream in(kExample);
  std::ofstream out(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#' || line.rfind("point", 0) == 0) {
      out << line << "\n";
      continue;
    }
    std::vector<std::string> fields;
    std::stringstream s(line);
    std::string field;
    while (std::getline(s, field, ',')) fields.push_back(field);
    for (int a = 0; a < 3; ++a) {
      char text[40];
      std::snprintf(text, sizeof(text), "%.17g", std::stod(fields[1 + a]) + shift[a]);
      fields[1 + a] = text;
    }
    for (size_t i = 0; i < fields.size(); ++i) out << (i > 0 ? "," : "") << fields[i];
    out << "\n";
  }
  return path;
}

int Lines(const std::string& text, const std::string& needle) {
  int count = 0;
  std::stringstream s(text);
  std::string line;
  while (std::getline(s, line)) count += line.find(needle) != std::string::npos ? 1 : 0;
  return count;
}

const json* LimitOf(const json& report, const std::string& flag) {
  for (const auto& l : report["limits"]) {
    if (l["flag"] == flag) return &l;
  }
  return nullptr;
}

TEST_F(FieldE2e, RecalibrateActivatesWithinLimitsAndKeepsCandidateOtherwise) {
  const std::string sid = CellWithSession();
  Json({"point", "import", "--cell", "c1", "--session", sid, kExample});

  // The cell's first calibration: the drift limits are not applicable.
  const std::vector<std::string> limits = {"--max-rms-mm",   "2", "--max-ci-mm",     "5",
                                           "--max-drift-mm", "1", "--max-drift-deg", "0.1"};
  std::vector<std::string> args = {"recalibrate", "--cell", "c1", "--session", sid, "--activate"};
  args.insert(args.end(), limits.begin(), limits.end());
  RunResult r = Cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json first = json::parse(r.out);
  EXPECT_EQ(first["verdict"], "ACTIVATED");
  EXPECT_EQ(first["version"], 1);
  EXPECT_EQ(first["state"], "ACTIVE");
  EXPECT_TRUE(first["active_before"].is_null());
  ASSERT_NE(LimitOf(first, "--max-drift-mm"), nullptr);
  EXPECT_TRUE((*LimitOf(first, "--max-drift-mm"))["value"].is_null());
  EXPECT_TRUE((*LimitOf(first, "--max-drift-mm"))["ok"].get<bool>());
  EXPECT_EQ(Json({"show", "--cell", "c1", "--active"})["version"], 1);

  // Re-solving the same points: every limit holds, --activate -> version 2
  // active. (The same command on the same data is the same job, exactly
  // once; a new --job-id makes it a new one.)
  std::vector<std::string> resolve = args;
  resolve.insert(resolve.end(), {"--job-id", "re-solve"});
  r = Cli(resolve);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json second = json::parse(r.out);
  EXPECT_EQ(second["verdict"], "ACTIVATED");
  EXPECT_EQ(second["version"], 2);
  EXPECT_EQ(second["active_before"], 1);
  EXPECT_EQ(second["failed"].size(), 0u);
  ASSERT_EQ(second["limits"].size(), 4u);
  for (const auto& l : second["limits"]) {
    EXPECT_TRUE(l["ok"].get<bool>()) << l.dump();
    EXPECT_TRUE(l["value"].is_number()) << l.dump();
    EXPECT_TRUE(l["threshold"].is_number()) << l.dump();
  }
  const double rms = (*LimitOf(second, "--max-rms-mm"))["value"].get<double>();
  EXPECT_NEAR(rms, second["rms_mm"].get<double>(), 0);
  EXPECT_NEAR((*LimitOf(second, "--max-drift-mm"))["value"].get<double>(), 0, 1e-6);
  const json active = Json({"show", "--cell", "c1", "--active"});
  EXPECT_EQ(active["version"], 2);
  EXPECT_EQ(active["state"], "ACTIVE");
  EXPECT_NEAR(active["rms_residual_mm"].get<double>(), rms, 1e-12);

  // Within limits without --activate: exit 0, stays CANDIDATE.
  args.erase(std::find(args.begin(), args.end(), "--activate"));
  r = Cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(r.out)["verdict"], "WITHIN_LIMITS");
  EXPECT_EQ(Json({"show", "--cell", "c1", "--version", "3"})["state"], "CANDIDATE");
  EXPECT_EQ(Json({"show", "--cell", "c1", "--active"})["version"], 2);

  // The rms limit fails, but by less than 2x: exit 10, CANDIDATE, not activated.
  const double tight = rms / 1.5;
  char tight_text[32];
  std::snprintf(tight_text, sizeof(tight_text), "%.6f", tight);
  r = Cli({"recalibrate", "--cell", "c1", "--session", sid, "--activate", "--max-rms-mm",
           tight_text, "--max-drift-mm", "1"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  json failed = json::parse(r.out);
  EXPECT_EQ(failed["verdict"], "CANDIDATE");
  EXPECT_EQ(failed["version"], 4);
  EXPECT_EQ(failed["state"], "CANDIDATE");
  EXPECT_FALSE(failed["activated"].get<bool>());
  EXPECT_EQ(failed["failed"], json::array({"--max-rms-mm"}));
  const json* rms_limit = LimitOf(failed, "--max-rms-mm");
  ASSERT_NE(rms_limit, nullptr);
  EXPECT_FALSE((*rms_limit)["ok"].get<bool>());
  EXPECT_FALSE((*rms_limit)["exceeded_2x"].get<bool>());
  EXPECT_NEAR((*rms_limit)["threshold"].get<double>(), std::stod(tight_text), 1e-12);
  EXPECT_TRUE((*LimitOf(failed, "--max-drift-mm"))["ok"].get<bool>());
  EXPECT_EQ(Lines(r.err, "limit failed"), 1) << r.err;
  EXPECT_NE(r.err.find("--max-rms-mm"), std::string::npos) << r.err;
  EXPECT_EQ(Json({"show", "--cell", "c1", "--version", "4"})["state"], "CANDIDATE");
  EXPECT_EQ(Json({"show", "--cell", "c1", "--active"})["version"], 2);

  // The table form: exit 10 as well, the failed limit marked.
  r = Cli({"recalibrate", "--cell", "c1", "--session", sid, "--max-rms-mm", tight_text}, "table");
  EXPECT_EQ(r.exit_code, 10) << r.err;
  EXPECT_NE(r.out.find("FAILED"), std::string::npos) << r.out;
}

TEST_F(FieldE2e, RecalibrateRejectsWhenALimitIsExceededMoreThanTwice) {
  const std::string sid = CellWithSession();
  Json({"point", "import", "--cell", "c1", "--session", sid, kExample});
  Json({"solve", "--cell", "c1", "--session", sid, "--method", "optimal"});
  Json({"activate", "--cell", "c1", "--version", "1", "--reason", "baseline"});

  // After a "crash": robot 2's base moved 10 mm along x of robot 1.
  const std::string moved_sid = Json({"session", "open", "--cell", "c1"}).value("session", "");
  const std::string moved = ShiftedExample(dir_ + "/moved.csv", Eigen::Vector3d(10, 0, 0));
  Json({"point", "import", "--cell", "c1", "--session", moved_sid, moved});

  // 10 mm > 2 x 4 mm: REJECTED; 10 mm in (5, 10] would only fail.
  RunResult r = Cli({"recalibrate", "--cell", "c1", "--session", moved_sid, "--activate",
                     "--max-drift-mm", "4", "--max-drift-deg", "0.01", "--max-rms-mm", "0.5"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  json report = json::parse(r.out);
  EXPECT_EQ(report["verdict"], "REJECTED");
  EXPECT_EQ(report["state"], "REJECTED");
  EXPECT_EQ(report["version"], 2);
  const json* drift = LimitOf(report, "--max-drift-mm");
  ASSERT_NE(drift, nullptr);
  EXPECT_NEAR((*drift)["value"].get<double>(), 10, 1e-6);
  EXPECT_EQ((*drift)["threshold"], 4.0);
  EXPECT_TRUE((*drift)["exceeded_2x"].get<bool>());
  EXPECT_TRUE((*LimitOf(report, "--max-drift-deg"))["ok"].get<bool>());
  // rms ~1.02 mm > 2 x 0.5 mm too: two failed limits, one line each.
  EXPECT_EQ(report["failed"], json::array({"--max-rms-mm", "--max-drift-mm"}));
  EXPECT_EQ(Lines(r.err, "limit failed"), 2) << r.err;

  const json stored = Json({"show", "--cell", "c1", "--version", "2"});
  EXPECT_EQ(stored["state"], "REJECTED");
  const std::string reason = stored["rejection"]["reason"];
  EXPECT_NE(reason.find("--max-drift-mm"), std::string::npos) << reason;
  EXPECT_NE(reason.find("--max-rms-mm"), std::string::npos) << reason;
  EXPECT_EQ(stored["rejection"]["actor"], "field-e2e");
  EXPECT_EQ(Json({"show", "--cell", "c1", "--active"})["version"], 1);

  // Exceeded by less than 2x (10 mm against 6 mm): only CANDIDATE.
  r = Cli(
      {"recalibrate", "--cell", "c1", "--session", moved_sid, "--activate", "--max-drift-mm", "6"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  EXPECT_EQ(json::parse(r.out)["verdict"], "CANDIDATE");
  EXPECT_EQ(Json({"show", "--cell", "c1", "--version", "3"})["state"], "CANDIDATE");
  EXPECT_EQ(Json({"show", "--cell", "c1", "--active"})["version"], 1);
}

TEST_F(FieldE2e, RecalibrateErrorsUseTheCommonExitStatuses) {
  const std::string sid = CellWithSession();
  // Bad limits: exit 2, nothing solved.
  EXPECT_EQ(Cli({"recalibrate", "--cell", "c1", "--session", sid, "--max-rms-mm", "-1"}).exit_code,
            2);
  EXPECT_EQ(Cli({"recalibrate", "--cell", "c1", "--session", sid, "--max-rms-mm", "nan"}).exit_code,
            2);
  EXPECT_EQ(Cli({"recalibrate", "--cell", "c1", "--session", sid, "--method", "x"}).exit_code, 2);
  // An empty session cannot be solved: FAILED_PRECONDITION, exit 3.
  EXPECT_EQ(Cli({"recalibrate", "--cell", "c1", "--session", sid, "--max-rms-mm", "1"}).exit_code,
            3);
  EXPECT_EQ(Cli({"recalibrate", "--cell", "nope", "--session", "1"}).exit_code, 4);
  EXPECT_EQ(Json({"history", "--cell", "c1"})["calibrations"].size(), 0u);
}

Eigen::Vector3d Array3(const json& v) {
  return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}

// Tool offsets estimated with the base frame on the server: points pushed as
// flange poses with the cell's (wrong by 2-3 mm) tool offsets, solved with
// both offsets estimated; the stored version carries the estimates, and
// `export --tool` prints them in the controller's tool-data form.
TEST_F(FieldE2e, ToolOffsetsAreEstimatedStoredAndExportedAsToolData) {
  const Eigen::Vector3d tool1(6.0, -2.0, 181.0), tool2(-1.0, 3.0, 214.0);
  const std::string sid = CellWithSession("t1", {"--tool1", "8,-2,179", "--tool2", "-1,6,216"});
  // floor:wall truth, Rz(150) Ry(90) Rz(-120), t = (1303.3, -102.3, 1386.3) mm.
  const double d = 3.14159265358979323846 / 180;
  const Eigen::Matrix3d b1_R_b2 = (Eigen::AngleAxisd(150 * d, Eigen::Vector3d::UnitZ()) *
                                   Eigen::AngleAxisd(90 * d, Eigen::Vector3d::UnitY()) *
                                   Eigen::AngleAxisd(-120 * d, Eigen::Vector3d::UnitZ()))
                                      .toRotationMatrix();
  const Eigen::Vector3d b1_t_b2(1303.3, -102.3, 1386.3);
  std::string csv =
      "point,pose1_x,pose1_y,pose1_z,pose1_a,pose1_b,pose1_c,pose2_x,pose2_y,pose2_z,pose2_a,"
      "pose2_b,pose2_c\n";
  for (int i = 0; i < 10; ++i) {
    const double s = i;
    const Eigen::Vector3d p1(700 + 60 * s, -300 + 70 * ((i * 7) % 10), 400 + 50 * ((i * 3) % 10));
    const Eigen::Vector3d p2 = b1_R_b2.transpose() * (p1 - b1_t_b2);
    const std::vector<double> k1 = {0, 0, 0, 37 * s, 20 * std::sin(s), 180 - 25 * std::cos(s)};
    const std::vector<double> k2 = {0, 0, 0, -29 * s, 15 * std::cos(2 * s), 170 + 20 * std::sin(s)};
    const Pose r1 = *PoseFromController(Convention::kKuka, k1);
    const Pose r2 = *PoseFromController(Convention::kKuka, k2);
    const Eigen::Vector3d f1 = p1 - r1.rotation * tool1, f2 = p2 - r2.rotation * tool2;
    csv += std::to_string(i + 1) + "," +
           Join({f1.x(), f1.y(), f1.z(), k1[3], k1[4], k1[5], f2.x(), f2.y(), f2.z(), k2[3], k2[4],
                 k2[5]}) +
           "\n";
  }
  const std::string path = WriteFile("tool_poses.csv", csv);
  Json({"point", "import", "--cell", "t1", "--session", sid, path, "--convention1", "kuka",
        "--convention2", "kuka"});

  const json nominal = Json({"solve", "--cell", "t1", "--session", sid, "--method", "optimal"});
  EXPECT_GT(nominal["rms_residual_mm"].get<double>(), 1.0);
  EXPECT_TRUE(nominal["tools"].empty());
  const json joint = Json({"solve", "--cell", "t1", "--session", sid, "--method", "optimal",
                           "--estimate-tools", "1,2", "--label", "tools"});
  ASSERT_EQ(joint["tools"].size(), 2u) << joint.dump();
  EXPECT_LT((Array3(joint["tools"][0]["offset_mm"]) - tool1).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((Array3(joint["tools"][1]["offset_mm"]) - tool2).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((Array3(joint["tools"][0]["nominal_mm"]) - Eigen::Vector3d(8, -2, 179)).norm(), 1e-9);
  EXPECT_LT((TranslationOf(joint) - b1_t_b2).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT(joint["max_residual_mm"].get<double>(), 1e-6);
  const int version = joint["version"].get<int>();

  // Stored: read back through the history, exported as KUKA TOOL_DATA.
  const json stored = Json({"show", "--cell", "t1", "--version", std::to_string(version)});
  ASSERT_EQ(stored["tools"].size(), 2u) << stored.dump();
  EXPECT_LT((Array3(stored["tools"][1]["offset_mm"]) - tool2).cwiseAbs().maxCoeff(), 1e-6);
  const json exported = Json({"export", "--cell", "t1", "--version", std::to_string(version),
                              "--tool", "1", "--convention", "kuka"});
  EXPECT_EQ(exported["names"], json({"X", "Y", "Z"}));
  EXPECT_LT((Array3(exported["values"]) - tool1).cwiseAbs().maxCoeff(), 1e-6);
  const RunResult table = Cli({"export", "--cell", "t1", "--version", std::to_string(version),
                               "--tool", "2", "--convention", "abb"},
                              "table");
  EXPECT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("ABB tooldata tframe.trans"), std::string::npos) << table.out;

  // A bundle of it replays offline, the offsets estimated again from the bundled poses.
  const std::string bundle = dir_ + "/tools_bundle.json";
  Json({"bundle", "export", "--cell", "t1", "--version", std::to_string(version), "-o", bundle});
  const json replay = Json({"solve", "--bundle", bundle});
  EXPECT_EQ(replay["result"], "bit for bit") << replay.dump();

  // Points without poses cannot give the offsets: exit 3, and the server's
  // field (options.robot1_tool.estimate) comes back as the CLI's flag.
  const std::string bare_sid = Json({"session", "open", "--cell", "t1"}).value("session", "");
  Json({"point", "import", "--cell", "t1", "--session", bare_sid, kExample});
  const RunResult bare =
      Cli({"solve", "--cell", "t1", "--session", bare_sid, "--estimate-tools", "1"});
  EXPECT_EQ(bare.exit_code, 3) << bare.err;
  EXPECT_NE(bare.err.find("--estimate-tools 1 needs robot 1's flange pose"), std::string::npos)
      << bare.err;
  EXPECT_EQ(bare.err.find("options."), std::string::npos) << bare.err;

  // The calibration without estimates has none to export: exit 3, and says why.
  const RunResult none =
      Cli({"export", "--cell", "t1", "--version", std::to_string(nominal["version"].get<int>()),
           "--tool", "1", "--convention", "kuka"});
  EXPECT_EQ(none.exit_code, 3);
  EXPECT_NE(none.err.find("--estimate-tools 1"), std::string::npos) << none.err;
}

}  // namespace
}  // namespace handclasp
