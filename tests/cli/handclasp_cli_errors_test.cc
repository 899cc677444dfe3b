// What the offline `solve` refuses, and how (the real `handclasp` binary;
// handclasp_cli_fixture.h): bad flags, non-finite CSV values and core row
// errors named by file line, and degenerate point sets.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/cli/handclasp_cli_fixture.h"

namespace handclasp::cli_test {
namespace {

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

}  // namespace
}  // namespace handclasp::cli_test
