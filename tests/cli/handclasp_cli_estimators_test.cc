// Estimator choice, robust fits, uncertainty and diagnostics of the offline
// `solve` (the real `handclasp` binary; handclasp_cli_fixture.h).
#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/cli/handclasp_cli_fixture.h"

namespace handclasp::cli_test {
namespace {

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

  for (const char* bad : {"-1", "0", "nan", "inf", "1e-9", "3e-126"}) {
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

}  // namespace
}  // namespace handclasp::cli_test
