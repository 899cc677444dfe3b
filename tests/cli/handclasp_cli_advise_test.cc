// `advise` through the real `handclasp` binary (handclasp_cli_fixture.h):
// next-point suggestions inside the workspace, and its flag checks.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/cli/handclasp_cli_fixture.h"

namespace handclasp::cli_test {
namespace {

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
}  // namespace handclasp::cli_test
