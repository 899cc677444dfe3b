// End-to-end tests of the plant commands of `handclasp`: exports for robot
// software (ros2, urdf, yaml) rebuilt with this file's own formulas and
// compared with the stored b1_R_b2 / b1_t_b2, and replayable bundles. The
// real handclaspd on a loopback port, driven by the real `handclasp`.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "tests/e2e/cli_process.h"
#include "tests/e2e/server_fixture.h"
#include "tests/e2e/server_process.h"

#ifndef HANDCLASP_EXAMPLE_CSV
#error "HANDCLASP_EXAMPLE_CSV must name deploy/examples/floor_wall_12.csv"
#endif

namespace handclasp {
namespace {

using nlohmann::json;
using testing::RunResult;
using testing::ServerProcess;

// The formulas the exports are checked against, written out here rather than
// taken from core/ (an independent code path).
Eigen::Matrix3d FromQuaternionXyzw(double x, double y, double z, double w) {
  const double n = std::sqrt(x * x + y * y + z * z + w * w);
  x /= n, y /= n, z /= n, w /= n;
  Eigen::Matrix3d r;
  r << 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),  //
      2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),   //
      2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y);
  return r;
}

// URDF: fixed axes, roll about x first, then pitch about y, then yaw about z.
Eigen::Matrix3d FromUrdfRpy(double roll, double pitch, double yaw) {
  const double cr = std::cos(roll), sr = std::sin(roll), cp = std::cos(pitch), sp = std::sin(pitch),
               cy = std::cos(yaw), sy = std::sin(yaw);
  Eigen::Matrix3d rx, ry, rz;
  rx << 1, 0, 0, 0, cr, -sr, 0, sr, cr;
  ry << cp, 0, sp, 0, 1, 0, -sp, 0, cp;
  rz << cy, -sy, 0, sy, cy, 0, 0, 0, 1;
  return rz * ry * rx;
}

std::vector<double> Numbers(const std::string& text) {
  std::vector<double> values;
  std::istringstream in(text);
  double v = 0;
  while (in >> v) values.push_back(v);
  return values;
}

// The value after `flag ` in a command line.
std::string FlagValue(const std::string& line, const std::string& flag) {
  const size_t at = line.find(" " + flag + " ");
  if (at == std::string::npos) return "";
  const size_t start = at + flag.size() + 2;
  return line.substr(start, line.find(' ', start) - start);
}

double Number(const std::string& text) {
  EXPECT_FALSE(text.empty());
  return std::strtod(text.c_str(), nullptr);
}

class PlantCliE2e : public testing::ServerFixture {
 protected:
  PlantCliE2e() : ServerFixture("plant-e2e") {}

  RunResult Cli(const std::vector<std::string>& args, const std::string& format = "json") {
    std::vector<std::string> all = {"--server", server_->target(), "--format", format};
    all.insert(all.end(), args.begin(), args.end());
    return testing::CliProcess(dir_, all).Wait(std::chrono::seconds(60));
  }
  json Json(const std::vector<std::string>& args) {
    const RunResult r = Cli(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    json j = json::parse(r.out, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << r.out;
    return j;
  }
  // A floor:wall cell with the example points, solved (version 1) and
  // activated; the stored calibration as `show` prints it.
  json Calibrated() {
    Json({"cell", "create", "--cell", "c1", "--mount1", "floor", "--mount2", "wall"});
    const std::string sid = Json({"session", "open", "--cell", "c1"}).value("session", "");
    Json({"point", "import", "--cell", "c1", "--session", sid, HANDCLASP_EXAMPLE_CSV});
    Json({"solve", "--cell", "c1", "--session", sid, "--method", "optimal"});
    Json({"activate", "--cell", "c1", "--version", "1", "--reason", "commissioning"});
    return Json({"show", "--cell", "c1", "--version", "1"});
  }
};

Eigen::Matrix3d RotationOf(const json& c) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) r(i, k) = c["rotation"][i][k].get<double>();
  }
  return r;
}

Eigen::Vector3d TranslationOf(const json& c) {
  return {c["translation_mm"][0].get<double>(), c["translation_mm"][1].get<double>(),
          c["translation_mm"][2].get<double>()};
}

TEST_F(PlantCliE2e, Ros2CommandLineRebuildsTheStoredTransform) {
  const json stored = Calibrated();
  const RunResult r = Cli({"export", "--cell", "c1", "--active", "--convention", "ros2"}, "table");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::istringstream lines(r.out);
  std::string comment, command;
  std::getline(lines, comment);
  std::getline(lines, command);
  EXPECT_EQ(comment.rfind("# cells/c1/calibrations/1 (ACTIVE)", 0), 0u) << comment;
  EXPECT_NE(comment.find("maps robot2_base coordinates into robot1_base"), std::string::npos);
  ASSERT_EQ(command.rfind("ros2 run tf2_ros static_transform_publisher ", 0), 0u) << command;
  EXPECT_EQ(FlagValue(command, "--frame-id"), "robot1_base");
  EXPECT_EQ(command.substr(command.rfind(' ') + 1), "robot2_base");
  EXPECT_NE(command.find("--child-frame-id robot2_base"), std::string::npos);
  const Eigen::Vector3d t_mm(1000.0 * Number(FlagValue(command, "--x")),
                             1000.0 * Number(FlagValue(command, "--y")),
                             1000.0 * Number(FlagValue(command, "--z")));
  const Eigen::Matrix3d r_from_q =
      FromQuaternionXyzw(Number(FlagValue(command, "--qx")), Number(FlagValue(command, "--qy")),
                         Number(FlagValue(command, "--qz")), Number(FlagValue(command, "--qw")));
  EXPECT_LT((r_from_q - RotationOf(stored)).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((t_mm - TranslationOf(stored)).cwiseAbs().maxCoeff(), 1e-9);
}

TEST_F(PlantCliE2e, UrdfJointRebuildsTheStoredTransformWithNamedFrames) {
  const json stored = Calibrated();
  const RunResult r = Cli({"export", "--cell", "c1", "--version", "1", "--convention", "urdf",
                           "--parent-frame", "cell1/r1_base", "--child-frame", "cell1/r2_base"},
                          "table");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.out, m,
                                std::regex("<joint name=\"([^\"]+)\" type=\"fixed\">\\s*"
                                           "<parent link=\"([^\"]+)\"/>\\s*"
                                           "<child link=\"([^\"]+)\"/>\\s*"
                                           "<origin xyz=\"([^\"]+)\" rpy=\"([^\"]+)\"/>\\s*"
                                           "</joint>")))
      << r.out;
  EXPECT_EQ(m[2], "cell1/r1_base");
  EXPECT_EQ(m[3], "cell1/r2_base");
  const std::vector<double> xyz = Numbers(m[4]);
  const std::vector<double> rpy = Numbers(m[5]);
  ASSERT_EQ(xyz.size(), 3u);
  ASSERT_EQ(rpy.size(), 3u);
  EXPECT_LT((FromUrdfRpy(rpy[0], rpy[1], rpy[2]) - RotationOf(stored)).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((1000.0 * Eigen::Vector3d(xyz[0], xyz[1], xyz[2]) - TranslationOf(stored))
                .cwiseAbs()
                .maxCoeff(),
            1e-9);
  EXPECT_NE(r.out.find("R = Rz(yaw) Ry(pitch) Rx(roll)"), std::string::npos);

  // The same numbers as JSON fields.
  const json j = Json({"export", "--cell", "c1", "--version", "1", "--convention", "urdf"});
  EXPECT_EQ(j["convention"], "urdf");
  EXPECT_EQ(j["parent_frame"], "robot1_base");
  EXPECT_EQ(j["child_frame"], "robot2_base");
  EXPECT_EQ(j["direction"].get<std::string>().rfind("parent_T_child", 0), 0u);
  const auto jrpy = j["rpy_rad"].get<std::vector<double>>();
  EXPECT_LT((FromUrdfRpy(jrpy[0], jrpy[1], jrpy[2]) - RotationOf(stored)).cwiseAbs().maxCoeff(),
            1e-9);
}

TEST_F(PlantCliE2e, YamlDocumentRebuildsTheStoredTransform) {
  const json stored = Calibrated();
  const RunResult r = Cli({"export", "--cell", "c1", "--active", "--convention", "yaml"}, "table");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // A flat mapping of "key: value" lines; flow maps "{a: 1, b: 2}".
  std::map<std::string, std::map<std::string, double>> maps;
  std::map<std::string, std::string> scalars;
  std::istringstream lines(r.out);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] == '#') continue;
    const size_t colon = line.find(": ");
    ASSERT_NE(colon, std::string::npos) << line;
    const std::string key = line.substr(0, colon);
    std::string value = line.substr(colon + 2);
    value = value.substr(0, value.find("  #"));
    if (!value.empty() && value[0] == '{') {
      std::regex entry("(\\w+): ([-0-9.eE+]+)");
      for (auto it = std::sregex_iterator(value.begin(), value.end(), entry);
           it != std::sregex_iterator(); ++it) {
        maps[key][(*it)[1]] = std::strtod((*it)[2].str().c_str(), nullptr);
      }
    } else {
      scalars[key] = value;
    }
  }
  EXPECT_EQ(scalars["parent_frame"], "robot1_base");
  EXPECT_EQ(scalars["child_frame"], "robot2_base");
  EXPECT_EQ(scalars["transform"], "parent_T_child");
  auto& t = maps["translation_m"];
  auto& q = maps["rotation_quaternion"];
  auto& rpy = maps["rotation_rpy_rad"];
  const Eigen::Matrix3d r_q = FromQuaternionXyzw(q["x"], q["y"], q["z"], q["w"]);
  const Eigen::Matrix3d r_rpy = FromUrdfRpy(rpy["roll"], rpy["pitch"], rpy["yaw"]);
  EXPECT_LT((r_q - RotationOf(stored)).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((r_rpy - RotationOf(stored)).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((1000.0 * Eigen::Vector3d(t["x"], t["y"], t["z"]) - TranslationOf(stored))
                .cwiseAbs()
                .maxCoeff(),
            1e-9);
  const std::vector<double> matrix = Numbers(
      std::regex_replace(scalars["rotation_matrix_row_major"], std::regex("[\\[\\],]"), " "));
  ASSERT_EQ(matrix.size(), 9u);
  for (int i = 0; i < 9; ++i) EXPECT_EQ(matrix[i], RotationOf(stored)(i / 3, i % 3)) << i;
}

TEST_F(PlantCliE2e, ExportRefusesABadFrameName) {
  Calibrated();
  const RunResult r = Cli({"export", "--cell", "c1", "--active", "--convention", "ros2",
                           "--child-frame", "robot 2; rm -rf /"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--child-frame"), std::string::npos) << r.err;
}

// ---------------------------------------------------------------------------
// Bundles

TEST_F(PlantCliE2e, BundleReplaysBitForBitAndCatchesChanges) {
  Json({"cell", "create", "--cell", "c1", "--mount1", "floor", "--mount2", "wall"});
  const std::string sid = Json({"session", "open", "--cell", "c1"}).value("session", "");
  Json({"point", "import", "--cell", "c1", "--session", sid, HANDCLASP_EXAMPLE_CSV});
  // A point with raw controller poses, and one excluded point.
  Json({"point", "add", "--cell", "c1", "--session", sid, "--pose1", "700,-50,800,10,20,30",
        "--convention1", "kuka", "--p2", "0,0,0"});
  Json({"point", "exclude", "--cell", "c1", "--session", sid, "--point", "13", "--reason",
        "not a handclasp"});
  const json v1 = Json({"solve", "--cell", "c1", "--session", sid, "--method", "robust"});
  ASSERT_EQ(v1["version"], 1);

  const std::string bundle = dir_ + "/v1.bundle.json";
  Json({"bundle", "export", "--cell", "c1", "--version", "1", "-o", bundle});
  json b = json::parse(testing::ReadAll(bundle));
  EXPECT_EQ(b["bundle_format"], 1);
  EXPECT_EQ(b["points"].size(), 13u);
  EXPECT_TRUE(b["points"][12].contains("robot1_pose")) << b["points"][12].dump();
  EXPECT_EQ(b["points"][12]["excluded"], true);
  EXPECT_EQ(b["calibration"]["estimator"], "ROBUST");
  EXPECT_EQ(b["calibration"]["point_set"]["sha256"], v1["point_set"]["sha256"]);
  EXPECT_TRUE(b["program"].contains("ceres"));

  // The server is not needed to replay.
  ASSERT_EQ(server_->Terminate(), 0);
  const RunResult replay =
      testing::CliProcess(dir_, {"--format", "json", "solve", "--bundle", bundle})
          .Wait(std::chrono::seconds(60));
  ASSERT_EQ(replay.exit_code, 0) << replay.err << replay.out;
  const json verdict = json::parse(replay.out);
  EXPECT_EQ(verdict["result"], "bit for bit");
  EXPECT_EQ(verdict["points_used"], 12);
  EXPECT_EQ(verdict["estimator_replayed"], "robust");

  auto replay_of = [&](const json& changed) {
    const std::string path = dir_ + "/changed.bundle.json";
    std::ofstream(path) << changed.dump();
    return testing::CliProcess(dir_, {"--format", "json", "solve", "--bundle", path})
        .Wait(std::chrono::seconds(60));
  };
  // A stored translation off by 1 micrometre: does not reproduce.
  json off = b;
  off["calibration"]["b1_t_b2_mm"]["x"] =
      off["calibration"]["b1_t_b2_mm"]["x"].get<double>() + 1e-3;
  const RunResult not_reproduced = replay_of(off);
  EXPECT_EQ(not_reproduced.exit_code, 1) << not_reproduced.out;
  EXPECT_EQ(json::parse(not_reproduced.out)["result"], "does not reproduce");
  // Off by one unit in the last place: within tolerance, not bit for bit.
  json ulp = b;
  const double x = ulp["calibration"]["b1_t_b2_mm"]["x"].get<double>();
  ulp["calibration"]["b1_t_b2_mm"]["x"] = std::nextafter(x, 1e300);
  const RunResult within = replay_of(ulp);
  EXPECT_EQ(within.exit_code, 0) << within.err;
  EXPECT_EQ(json::parse(within.out)["result"], "within tolerance");
  // A bundled point moved: its hash no longer matches.
  json moved = b;
  moved["points"][0]["b1_p_mm"]["x"] = moved["points"][0]["b1_p_mm"]["x"].get<double>() + 0.5;
  const RunResult tampered = replay_of(moved);
  EXPECT_EQ(tampered.exit_code, 2);
  EXPECT_NE(tampered.err.find("point_set.sha256"), std::string::npos) << tampered.err;
}

// ---------------------------------------------------------------------------
// The plant report

TEST_F(PlantCliE2e, ReportAllOrdersCellsByAttentionAndLinksTheirReports) {
  const std::vector<std::string> cells = {"a-ok", "b-waiting", "c-rejected", "d-new"};
  std::map<std::string, std::string> sessions;
  for (const std::string& c : cells) {
    Json({"cell", "create", "--cell", c, "--mount1", "floor", "--mount2", "wall", "--display-name",
          "<" + c + ">"});
    if (c == "d-new") continue;
    sessions[c] = Json({"session", "open", "--cell", c}).value("session", "");
    Json({"point", "import", "--cell", c, "--session", sessions[c], HANDCLASP_EXAMPLE_CSV});
    Json({"solve", "--cell", c, "--session", sessions[c], "--method", "optimal"});
  }
  Json({"activate", "--cell", "a-ok", "--version", "1", "--reason", "first"});
  Json({"solve", "--cell", "a-ok", "--session", sessions["a-ok"], "--method", "paper"});
  Json({"activate", "--cell", "a-ok", "--version", "2", "--reason", "second"});
  Json({"activate", "--cell", "c-rejected", "--version", "1", "--reason", "first"});
  Json({"solve", "--cell", "c-rejected", "--session", sessions["c-rejected"], "--method", "paper"});
  Json({"reject", "--cell", "c-rejected", "--version", "2", "--reason", "drift > limit"});

  const std::string page = dir_ + "/plant.html";
  const json written = Json({"report", "--all", "-o", page});
  EXPECT_EQ(written["cells"].size(), 4u);
  const std::string html = testing::ReadAll(page);
  ASSERT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  std::vector<std::string> order;
  const std::regex row("data-cell=\"([^\"]+)\"");
  for (auto it = std::sregex_iterator(html.begin(), html.end(), row); it != std::sregex_iterator();
       ++it) {
    order.push_back((*it)[1]);
  }
  // Nothing active with a candidate; the rejected recalibration; never
  // calibrated; calibrated.
  EXPECT_EQ(order, (std::vector<std::string>{"b-waiting", "c-rejected", "d-new", "a-ok"}));
  for (const std::string& c : cells) {
    EXPECT_NE(html.find("href=\"plant." + c + ".html\""), std::string::npos) << c;
    const std::string report = testing::ReadAll(dir_ + "/plant." + c + ".html");
    EXPECT_EQ(report.rfind("<!DOCTYPE html>", 0), 0u) << c;
  }
  EXPECT_NE(html.find("&lt;a-ok&gt;"), std::string::npos);
  EXPECT_EQ(html.find("<a-ok>"), std::string::npos);
  EXPECT_NE(html.find("drift &gt; limit"), std::string::npos);
  EXPECT_NE(html.find("v1 &#8594; v2"), std::string::npos);  // a-ok's last change
}

}  // namespace
}  // namespace handclasp
