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

}  // namespace
}  // namespace handclasp
