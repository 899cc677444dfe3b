// End-to-end tests of the CLI's spool (client/cli/spool.h): the real
// handclaspd, stopped and restarted on the same port with the same database,
// driven by the real `handclasp` binary with --spool: nothing pushed while the
// server is away is lost, and every point lands exactly once however the
// flush is interrupted.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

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
using testing::CliProcess;
using testing::ReadAll;
using testing::RunResult;
using testing::ServerProcess;
using Clock = std::chrono::steady_clock;

class SpoolE2e : public testing::ServerFixture {
 protected:
  SpoolE2e() : ServerFixture("spool-e2e") {}
  void SetUp() override {
    ServerFixture::SetUp();
    if (HasFatalFailure()) return;
    spool_ = dir_ + "/spool";
    target_ = server_->target();
  }

  void StopServer() { ASSERT_EQ(server_->Terminate(), 0) << server_->stderr_text(); }
  void RestartServer() {
    std::string error;
    bool started = false;
    for (int attempt = 0; attempt < 50 && !started; ++attempt) {  // the port may linger
      started = server_->Start(&error, target_);
      if (!started) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_TRUE(started) << error;
    ASSERT_TRUE(server_->WaitServing());
  }

  std::vector<std::string> Args(const std::vector<std::string>& args) const {
    std::vector<std::string> all = {"--server", target_, "--format", "json", "--spool", spool_};
    all.insert(all.end(), args.begin(), args.end());
    return all;
  }
  RunResult Cli(const std::vector<std::string>& args) {
    return CliProcess(dir_, Args(args)).Wait();
  }
  json Json(const std::vector<std::string>& args, int expected_exit = 0) {
    const RunResult r = Cli(args);
    EXPECT_EQ(r.exit_code, expected_exit) << r.err;
    json j = json::parse(r.out, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << r.out << r.err;
    return j;
  }

  // Cell c1 with an open session; its id.
  std::string CellWithSession() {
    Json({"cell", "create", "--cell", "c1", "--mount1", "floor", "--mount2", "wall"});
    return Json({"session", "open", "--cell", "c1"}).value("session", "");
  }
  int64_t PointCount(const std::string& sid) {
    return Json({"session", "get", "--cell", "c1", "--session", sid}).value("point_count", -1);
  }
  // The entry files in the spool folder (read directly, not through the CLI).
  size_t EntryFiles() const {
    size_t n = 0;
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(spool_, ec)) {
      const std::string name = e.path().filename().string();
      if (name[0] != '.' && e.path().extension() == ".json") ++n;
    }
    return n;
  }
  // Polls until at most `n` entries are left (or 60 s passed).
  void WaitEntriesAtMost(size_t n) const {
    const auto deadline = Clock::now() + std::chrono::seconds(60);
    while (EntryFiles() > n && Clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  size_t Spooled() { return Json({"spool", "list"})["entries"].size(); }

  // A CSV of n distinct points.
  std::string WriteCsv(size_t n, const std::string& name) {
    std::string path = dir_ + "/" + name;
    std::ofstream out(path);
    out << "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n";
    for (size_t i = 0; i < n; ++i) {
      const double x = static_cast<double>(i);
      out << 100 + x * 0.01 << "," << -50 + x * 0.003 << "," << 700 + (i % 97) << ","
          << -700 - x * 0.02 << "," << 180 + (i % 31) << "," << 1000 + x * 0.005 << "\n";
    }
    return path;
  }

  std::string spool_;
  std::string target_;
};

TEST_F(SpoolE2e, AddWhileDownIsSpooledAndFlushedExactlyOnce) {
  const std::string sid = CellWithSession();
  ASSERT_FALSE(sid.empty());
  StopServer();

  const RunResult add = Cli({"point", "add", "--cell", "c1", "--session", sid, "--p1", "1,2,3",
                             "--p2", "4,5,6", "--request-id", "cell-pc-1"});
  ASSERT_EQ(add.exit_code, 0) << add.err;
  EXPECT_NE(add.err.find("spooled"), std::string::npos) << add.err;
  json j = json::parse(add.out);
  EXPECT_EQ(j["spooled"], true);
  EXPECT_EQ(j["request_id"], "cell-pc-1");

  json list = Json({"spool", "list"});
  ASSERT_EQ(list["entries"].size(), 1u);
  EXPECT_EQ(list["entries"][0]["request_id"], "cell-pc-1");
  EXPECT_EQ(list["entries"][0]["session"], "cells/c1/sessions/" + sid);
  EXPECT_EQ(list["entries"][0]["points"], 1);

  // Flushing while the server is still away keeps the entry (exit 5).
  const RunResult early = Cli({"spool", "flush"});
  EXPECT_EQ(early.exit_code, 5) << early.err;
  EXPECT_EQ(Spooled(), 1u);

  RestartServer();
  json flushed = Json({"spool", "flush"});
  EXPECT_EQ(flushed["sent"], 1);
  EXPECT_EQ(flushed["remaining"], 0);
  EXPECT_EQ(PointCount(sid), 1);
  json points = Json({"point", "list", "--cell", "c1", "--session", sid});
  ASSERT_EQ(points["points"].size(), 1u);

  json again = Json({"spool", "flush"});
  EXPECT_EQ(again["sent"], 0);
  EXPECT_EQ(PointCount(sid), 1);
  EXPECT_EQ(Spooled(), 0u);
}

// A crash between creating a .tmp- file and renaming it into place leaves
// the temp file behind (it never was an entry). The next flush removes it
// once it is older than any write in progress can be; a fresh one stays.
TEST_F(SpoolE2e, StaleTempFilesOfACrashAreRemovedAtTheNextFlush) {
  const std::string sid = CellWithSession();
  ASSERT_FALSE(sid.empty());
  std::filesystem::create_directories(spool_);
  const std::string stale = spool_ + "/.tmp-00000000000000000001-0001-crashed.json";
  const std::string fresh = spool_ + "/.tmp-00000000000000000002-0002-writing.json";
  std::ofstream(stale) << "{\"format\": \"handclasp-spool-1\", \"requ";
  std::ofstream(fresh) << "{";
  const auto an_hour_ago = std::filesystem::file_time_type::clock::now() - std::chrono::hours(1);
  std::filesystem::last_write_time(stale, an_hour_ago);

  const json flushed = Json({"spool", "flush"});
  EXPECT_EQ(flushed["removed_temps"], 1);
  EXPECT_EQ(flushed["rejected"].size(), 0u);
  EXPECT_FALSE(std::filesystem::exists(stale));
  EXPECT_TRUE(std::filesystem::exists(fresh));
  EXPECT_EQ(Spooled(), 0u);
}

TEST_F(SpoolE2e, TheNextCommandFlushesFirst) {
  const std::string sid = CellWithSession();
  StopServer();
  for (int i = 0; i < 3; ++i) {
    const std::string v = std::to_string(i + 1);
    ASSERT_EQ(Cli({"point", "add", "--cell", "c1", "--session", sid, "--p1", v + ",2,3", "--p2",
                   "4,5," + v})
                  .exit_code,
              0);
  }
  EXPECT_EQ(Spooled(), 3u);
  RestartServer();
  const RunResult r = Cli({"point", "list", "--cell", "c1", "--session", sid});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(r.out)["points"].size(), 3u);
  EXPECT_NE(r.err.find("sent 3 spooled"), std::string::npos) << r.err;
  EXPECT_EQ(Spooled(), 0u);
}

TEST_F(SpoolE2e, NonTransientErrorsAreNotSpooled) {
  CellWithSession();
  const RunResult r =
      Cli({"point", "add", "--cell", "c1", "--session", "999", "--p1", "1,2,3", "--p2", "4,5,6"});
  EXPECT_EQ(r.exit_code, 4) << r.err;  // NOT_FOUND, as without a spool
  EXPECT_EQ(Spooled(), 0u);
}

TEST_F(SpoolE2e, FlushKilledMidwayThenFlushedAgainStoresEveryPointOnce) {
  const std::string sid = CellWithSession();
  const std::string csv = WriteCsv(30000, "big.csv");  // 30 batches of 1000
  StopServer();
  json spooled = Json({"point", "import", "--cell", "c1", "--session", sid, csv});
  EXPECT_EQ(spooled["spooled"], true);
  EXPECT_EQ(spooled["spooled_batches"], 30);
  // And a few single points on top.
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(Cli({"point", "add", "--cell", "c1", "--session", sid, "--p1",
                   std::to_string(i) + ",0,0", "--p2", "0,0,1"})
                  .exit_code,
              0);
  }
  ASSERT_EQ(Spooled(), 33u);
  RestartServer();

  // Two flushes, each SIGKILLed once it has sent a few entries.
  int killed_midway = 0;
  for (size_t sent_before_kill : {3u, 10u}) {
    CliProcess flush(dir_, Args({"spool", "flush"}));
    const size_t start = EntryFiles();
    WaitEntriesAtMost(start > sent_before_kill ? start - sent_before_kill : 0);
    if (flush.Kill9() && EntryFiles() > 0) ++killed_midway;
  }
  EXPECT_GE(killed_midway, 1);
  EXPECT_GT(EntryFiles(), 0u);
  json flushed = Json({"spool", "flush"});
  EXPECT_EQ(flushed["remaining"], 0);
  EXPECT_EQ(PointCount(sid), 30003);
  json again = Json({"spool", "flush"});
  EXPECT_EQ(again["sent"], 0);
  EXPECT_EQ(PointCount(sid), 30003);
}

TEST_F(SpoolE2e, ServerGoneMidFlushThenFlushedAgainStoresEveryPointOnce) {
  const std::string sid = CellWithSession();
  const std::string csv = WriteCsv(20000, "big.csv");
  StopServer();
  ASSERT_EQ(Json({"point", "import", "--cell", "c1", "--session", sid, csv})["spooled_batches"],
            20);
  RestartServer();
  {
    CliProcess flush(dir_, Args({"spool", "flush", "--timeout", "2"}));
    WaitEntriesAtMost(17);
    server_->Kill9();  // the server dies mid-flush (maybe mid-batch)
    const RunResult r = flush.Wait();
    EXPECT_TRUE(r.exit_code == 0 || r.exit_code == 5) << r.exit_code << " " << r.err;
  }
  RestartServer();
  json flushed = Json({"spool", "flush"});
  EXPECT_EQ(flushed["remaining"], 0);
  EXPECT_EQ(PointCount(sid), 20000);
  EXPECT_EQ(Spooled(), 0u);
}

TEST_F(SpoolE2e, ImportSpooledWhileDownThenImportedAgainStoresNothingNew) {
  const std::string sid = CellWithSession();
  StopServer();
  json spooled = Json({"point", "import", "--cell", "c1", "--session", sid, HANDCLASP_EXAMPLE_CSV});
  EXPECT_EQ(spooled["spooled"], true);
  EXPECT_EQ(spooled["spooled_points"], 12);
  RestartServer();
  json flushed = Json({"spool", "flush"});
  EXPECT_EQ(flushed["sent"], 1);
  EXPECT_EQ(flushed["points"], 12);
  json again = Json({"point", "import", "--cell", "c1", "--session", sid, HANDCLASP_EXAMPLE_CSV});
  EXPECT_EQ(again["new_points"], 0);
  EXPECT_EQ(again["replayed"], true);
  EXPECT_EQ(PointCount(sid), 12);
}

TEST_F(SpoolE2e, ARejectedEntryGoesToRejectedAndDoesNotBlockTheQueue) {
  const std::string sid = CellWithSession();
  StopServer();
  ASSERT_EQ(Cli({"point", "add", "--cell", "c1", "--session", "999", "--p1", "1,2,3", "--p2",
                 "4,5,6", "--request-id", "bad-one"})
                .exit_code,
            0);
  ASSERT_EQ(Cli({"point", "add", "--cell", "c1", "--session", sid, "--p1", "1,2,3", "--p2", "4,5,6",
                 "--request-id", "good-one"})
                .exit_code,
            0);
  RestartServer();
  const RunResult r = Cli({"spool", "flush"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("rejected"), std::string::npos) << r.err;
  json j = json::parse(r.out);
  EXPECT_EQ(j["sent"], 1);
  EXPECT_EQ(j["rejected"].size(), 1u);
  EXPECT_EQ(PointCount(sid), 1);
  json list = Json({"spool", "list"});
  EXPECT_EQ(list["entries"].size(), 0u);
  ASSERT_EQ(list["rejected"].size(), 1u);
  const std::string name = list["rejected"][0];
  EXPECT_NE(name.find("bad-one"), std::string::npos);
  const std::string error = ReadAll(spool_ + "/rejected/" + name + ".error");
  EXPECT_NE(error.find("999"), std::string::npos) << error;
}

TEST_F(SpoolE2e, NoProgressBarWithoutATerminal) {
  const std::string sid = CellWithSession();
  const std::string csv = WriteCsv(3500, "four.csv");
  const RunResult r = Cli({"point", "import", "--cell", "c1", "--session", sid, csv});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(r.out)["batches"], 4);
  EXPECT_EQ(r.err.find('\r'), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("[="), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("batches"), std::string::npos) << r.err;
}

TEST_F(SpoolE2e, TheSpoolFromTheEnvironmentAndTheTable) {
  const std::string sid = CellWithSession();
  StopServer();
  const std::string env_spool = dir_ + "/env-spool";
  setenv("HANDCLASP_SPOOL", env_spool.c_str(), 1);
  const RunResult add =
      CliProcess(dir_, {"--server", target_, "point", "add", "--cell", "c1", "--session", sid,
                        "--p1", "1,2,3", "--p2", "4,5,6", "--request-id", "from-env"})
          .Wait();
  const RunResult table = CliProcess(dir_, {"spool", "list"}).Wait();
  unsetenv("HANDCLASP_SPOOL");
  ASSERT_EQ(add.exit_code, 0) << add.err;
  EXPECT_NE(add.out.find("spooled"), std::string::npos) << add.out;
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("request id"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("from-env"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("cells/c1/sessions/" + sid), std::string::npos) << table.out;
  EXPECT_TRUE(std::filesystem::exists(env_spool));
  EXPECT_EQ(EntryFiles(), 0u);  // nothing in --spool's folder

  const RunResult no_spool = CliProcess(dir_, {"spool", "list"}).Wait();
  EXPECT_EQ(no_spool.exit_code, 2);
  EXPECT_NE(no_spool.err.find("HANDCLASP_SPOOL"), std::string::npos) << no_spool.err;
}

}  // namespace
}  // namespace handclasp
