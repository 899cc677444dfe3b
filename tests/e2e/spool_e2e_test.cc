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

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "tests/e2e/cli_process.h"
#include "tests/e2e/server_fixture.h"
#include "tests/e2e/server_process.h"

#ifndef HANDCLASP_CLI_PATH
#error "HANDCLASP_CLI_PATH must name the handclasp binary"
#endif
#ifndef HANDCLASPD_PATH
#error "HANDCLASPD_PATH must name the handclaspd binary"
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

  // One point add of the spool's tests; `extra` after the cell and session.
  std::vector<std::string> Add(const std::string& session, const std::string& request_id,
                               const std::string& p1 = "1,2,3") const {
    return {"point", "add", "--cell", "c1",    "--session",    session,
            "--p1",  p1,    "--p2",   "4,5,6", "--request-id", request_id};
  }
  void Spool(const std::vector<std::string>& add) {
    const RunResult r = Cli(add);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    ASSERT_NE(r.out.find("spooled"), std::string::npos) << r.out;
  }
  std::vector<std::string> RejectedFiles() const {
    std::vector<std::string> names;
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(spool_ + "/rejected", ec)) {
      if (e.path().extension() == ".json") names.push_back(e.path().filename().string());
    }
    std::sort(names.begin(), names.end());  // the spool's order: names start with the time
    return names;
  }

  // With the server away, spools a good batch for `good_sid`, then each of
  // `bad` (a point add) followed by another good batch; brings the server
  // back and flushes once. Each bad batch must be moved to rejected/, its
  // .error naming `reasons[i]`, and every good batch behind it delivered in
  // the same flush.
  void ExpectRejectedAndTheRestDelivered(const std::string& good_sid,
                                         const std::vector<std::vector<std::string>>& bad,
                                         const std::vector<std::string>& reasons) {
    ASSERT_EQ(bad.size(), reasons.size());
    const int64_t before = PointCount(good_sid);
    StopServer();
    Spool(Add(good_sid, "good-0", "1,0,0"));
    for (size_t i = 0; i < bad.size(); ++i) {
      Spool(bad[i]);
      Spool(Add(good_sid, "good-" + std::to_string(i + 1), std::to_string(i + 2) + ",0,0"));
    }
    RestartServer();
    const RunResult r = Cli({"spool", "flush"});
    EXPECT_EQ(r.exit_code, 2) << r.out << r.err;  // some rejected, nothing waiting
    const json j = json::parse(r.out, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << r.out << r.err;
    EXPECT_EQ(j["sent"], bad.size() + 1) << r.out;
    EXPECT_EQ(j["remaining"], 0) << r.out;
    EXPECT_EQ(j["kept"].size(), 0u) << r.out;
    ASSERT_EQ(j["rejected"].size(), bad.size()) << r.out;
    EXPECT_EQ(PointCount(good_sid), before + static_cast<int64_t>(bad.size()) + 1);
    EXPECT_EQ(EntryFiles(), 0u);
    const std::vector<std::string> rejected = RejectedFiles();
    ASSERT_EQ(rejected.size(), bad.size());
    for (size_t i = 0; i < bad.size(); ++i) {
      const std::string& message = j["rejected"][i];
      EXPECT_NE(message.find("reason " + reasons[i]), std::string::npos) << message;
      const std::string error = ReadAll(spool_ + "/rejected/" + rejected[i] + ".error");
      EXPECT_NE(error.find("reason " + reasons[i]), std::string::npos) << error;
    }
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

// --- decisions on the server's reason (spool.h DecideSpooledEntry) ---------

// A full session answers RESOURCE_EXHAUSTED, as a full disk does; only the
// reason SESSION_FULL says retrying never helps. Filled through the client
// library in batches of 10,000 (the API's largest), as no server flag lowers
// the limit.
TEST_F(SpoolE2e, ABatchForAFullSessionIsRejectedAndTheBatchesBehindItAreDelivered) {
  const std::string good = CellWithSession();
  const std::string full = Json({"session", "open", "--cell", "c1"}).value("session", "");
  ASSERT_FALSE(full.empty());
  {
    client::ConnectionOptions options;
    options.target = target_;
    options.timeout = std::chrono::seconds(60);
    options.actor = "spool-e2e";
    client::Client client(options);
    constexpr int kBatch = 10000;
    constexpr int64_t kLimit = 100000;  // db/store.h kMaxPointsPerSession
    for (int64_t b = 0; b < kLimit / kBatch; ++b) {
      v1::AddPointsRequest request;
      request.set_parent("cells/c1/sessions/" + full);
      request.set_request_id("fill-" + std::to_string(b));
      for (int i = 0; i < kBatch; ++i) {
        const double x = static_cast<double>(b * kBatch + i);
        v1::Point* p = request.add_points();
        p->mutable_b1_p_mm()->set_x(x * 0.001);
        p->mutable_b1_p_mm()->set_y(1);
        p->mutable_b1_p_mm()->set_z(2);
        p->mutable_b2_p_mm()->set_x(3);
        p->mutable_b2_p_mm()->set_y(x * 0.001);
        p->mutable_b2_p_mm()->set_z(4);
      }
      auto added = client.AddPoints(request);
      ASSERT_TRUE(added.ok()) << added.status().message();
    }
  }
  ASSERT_EQ(PointCount(full), 100000);
  ExpectRejectedAndTheRestDelivered(good, {Add(full, "to-full")}, {"SESSION_FULL"});
  EXPECT_EQ(PointCount(full), 100000);
}

TEST_F(SpoolE2e, ABatchForAClosedSessionIsRejectedAndTheBatchesBehindItAreDelivered) {
  const std::string good = CellWithSession();
  const std::string closed = Json({"session", "open", "--cell", "c1"}).value("session", "");
  ASSERT_FALSE(closed.empty());
  Json({"session", "close", "--cell", "c1", "--session", closed});
  ExpectRejectedAndTheRestDelivered(good, {Add(closed, "to-closed")}, {"SESSION_CLOSED"});
  EXPECT_EQ(PointCount(closed), 0);
}

// The API deletes neither cells nor sessions; a session and a cell that do
// not exist stand in for deleted ones (the server answers the same).
TEST_F(SpoolE2e, BatchesForAMissingSessionAndCellAreRejectedAndTheRestDelivered) {
  const std::string good = CellWithSession();
  std::vector<std::string> no_cell = Add("1", "to-no-cell");
  no_cell[3] = "gone";  // --cell gone
  ExpectRejectedAndTheRestDelivered(good, {Add("999999", "to-no-session"), no_cell},
                                    {"NOT_FOUND", "NOT_FOUND"});
}

TEST_F(SpoolE2e, AnInvalidBatchAndAReusedRequestIdAreRejectedAndTheRestDelivered) {
  const std::string good = CellWithSession();
  // The request id is taken on the server by other points before the cut.
  ASSERT_EQ(Cli(Add(good, "taken", "7,7,7")).exit_code, 0);
  ExpectRejectedAndTheRestDelivered(
      good, {Add(good, "too-far", "200000,0,0"), Add(good, "taken", "8,8,8")},
      {"INVALID_FIELD", "REQUEST_ID_REUSED"});
}

// With the server away nothing is rejected, whatever would be: every entry
// stays, in order, and goes once the server is back.
TEST_F(SpoolE2e, AStoppedServerKeepsEveryEntry) {
  const std::string good = CellWithSession();
  StopServer();
  Spool(Add(good, "first"));
  Spool(Add("999999", "doomed"));
  Spool(Add(good, "last", "2,2,2"));
  for (int i = 0; i < 2; ++i) {
    const RunResult r = Cli({"spool", "flush"});
    EXPECT_EQ(r.exit_code, 5) << r.err;
    EXPECT_EQ(EntryFiles(), 3u);
    EXPECT_TRUE(RejectedFiles().empty());
  }
  RestartServer();
  const RunResult r = Cli({"spool", "flush"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(PointCount(good), 2);
  EXPECT_EQ(RejectedFiles().size(), 1u);
  EXPECT_EQ(EntryFiles(), 0u);
}

// The hash of `token` for a tokens file line (`handclaspd hash-token`).
std::string HashToken(const std::string& token) {
  const std::string command =
      "printf '%s\\n' '" + token + "' | " + std::string(HANDCLASPD_PATH) + " hash-token";
  FILE* pipe = popen(command.c_str(), "r");
  std::string out;
  if (pipe == nullptr) return out;
  char buf[256];
  while (fgets(buf, sizeof buf, pipe) != nullptr) out += buf;
  pclose(pipe);
  while (!out.empty() && out.back() == '\n') out.pop_back();
  return out;
}

// PERMISSION_DENIED for one cell is kept, not rejected (the batch is right;
// the token lacks that cell, which a person can change), and does not hold
// back the batches behind it; the next flush with a token that may write
// there delivers it.
TEST_F(SpoolE2e, ABatchWithoutPermissionIsKeptAndTheBatchesBehindItAreDelivered) {
  constexpr const char* kAdmin = "admin-token-spool-e2e-1";
  constexpr const char* kCellPc = "cellpc-token-spool-e2e-2";
  const std::string admin_hash = HashToken(kAdmin);
  const std::string pc_hash = HashToken(kCellPc);
  ASSERT_EQ(admin_hash.size(), 64u);
  ASSERT_EQ(pc_hash.size(), 64u);
  const std::string tokens = dir_ + "/tokens";
  std::ofstream(tokens) << admin_hash << " admin name=alice\n"
                        << pc_hash << " cell-pc cells=c1 name=pc-c1\n";
  StopServer();
  server_->set_extra_args({"--tokens", tokens});
  RestartServer();
  const auto as = [this](const char* token, std::vector<std::string> args) {
    args.insert(args.begin(), {"--token", token});
    return Cli(args);
  };
  for (const char* cell : {"c1", "c2"}) {
    ASSERT_EQ(
        as(kAdmin, {"cell", "create", "--cell", cell, "--mount1", "floor", "--mount2", "wall"})
            .exit_code,
        0);
  }
  const auto open = [&](const char* cell) {
    const RunResult r = as(kAdmin, {"session", "open", "--cell", cell});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return json::parse(r.out, nullptr, false).value("session", "");
  };
  const std::string s1 = open("c1");
  const std::string s2 = open("c2");
  StopServer();
  std::vector<std::string> to_c2 = Add(s2, "to-c2");
  to_c2[3] = "c2";
  ASSERT_EQ(as(kCellPc, to_c2).exit_code, 0);
  ASSERT_EQ(as(kCellPc, Add(s1, "to-c1")).exit_code, 0);
  RestartServer();

  const RunResult pc = as(kCellPc, {"spool", "flush"});
  EXPECT_EQ(pc.exit_code, 6) << pc.err;  // PERMISSION_DENIED
  const json j = json::parse(pc.out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << pc.out << pc.err;
  EXPECT_EQ(j["sent"], 1);
  EXPECT_EQ(j["remaining"], 1);
  ASSERT_EQ(j["kept"].size(), 1u);
  EXPECT_NE(j["kept"][0].get<std::string>().find("reason PERMISSION_DENIED"), std::string::npos)
      << j["kept"][0];
  EXPECT_TRUE(RejectedFiles().empty());
  EXPECT_EQ(EntryFiles(), 1u);

  const RunResult admin = as(kAdmin, {"spool", "flush"});
  EXPECT_EQ(admin.exit_code, 0) << admin.err;
  EXPECT_EQ(EntryFiles(), 0u);
  const auto count = [&](const char* cell, const std::string& sid) {
    const RunResult r = as(kAdmin, {"session", "get", "--cell", cell, "--session", sid});
    return json::parse(r.out, nullptr, false).value("point_count", -1);
  };
  EXPECT_EQ(count("c1", s1), 1);
  EXPECT_EQ(count("c2", s2), 1);
}

}  // namespace
}  // namespace handclasp
