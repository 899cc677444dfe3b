// Several server addresses through the real handclaspd: two servers on two
// separate SQLite files (so that reading each server tells which one served
// a call), the real client library and the real `handclasp`.
//   - Calls go round-robin, per call: cells created through "A,B" land
//     alternately on A and B; reads alternate too (host names work:
//     "localhost:PA,localhost:PB").
//   - A server killed with SIGKILL: reads, writes with request ids and
//     CreateCell keep succeeding through the other one within their deadline;
//     a repeated request id is answered as a replay; the server restarted on
//     its port gets calls again.
//   - A watch on the killed server resumes on the other after the last
//     sequence it saw (the library, and `handclasp watch`).
//   - `handclasp --server A,B`: spread, failover, and the errors of a wrong
//     list (an empty address, a bad port, a duplicate; also from
//     $HANDCLASP_SERVER), each naming --server.
#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "tests/e2e/cli_process.h"
#include "tests/e2e/floor_wall_points.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using nlohmann::json;
using testing::AddPointsTo;
using testing::CliProcess;
using testing::RunResult;
using testing::ServerProcess;
using Clock = std::chrono::steady_clock;

constexpr const char* kActor = "multi-e2e";

v1::Cell FloorWall() {
  v1::Cell c;
  c.mutable_robot1()->set_mount("floor");
  c.mutable_robot2()->set_mount("wall");
  return c;
}

class MultiServerE2e : public ::testing::Test {
 protected:
  void SetUp() override {
    setenv("HANDCLASP_ACTOR", kActor, 1);
    unsetenv("HANDCLASP_SERVER");
    unsetenv("HANDCLASP_SPOOL");
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    for (const char* name : {"a", "b"}) {
      const std::string sub = dir_ + "/" + name;
      ASSERT_EQ(mkdir(sub.c_str(), 0755), 0);
      servers_.push_back(std::make_unique<ServerProcess>(sub, sub + "/handclasp.db"));
      std::string error;
      ASSERT_TRUE(servers_.back()->Start(&error)) << error;
      ASSERT_TRUE(servers_.back()->WaitServing()) << servers_.back()->stderr_text();
    }
  }

  void TearDown() override {
    for (auto& server : servers_) {
      if (server->running()) {
        EXPECT_EQ(server->Terminate(), 0) << server->stderr_text();
      }
    }
    servers_.clear();
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  ServerProcess& A() { return *servers_[0]; }
  ServerProcess& B() { return *servers_[1]; }
  std::string Both() const { return servers_[0]->target() + "," + servers_[1]->target(); }

  // A client of one server only (to read what that server stored).
  std::unique_ptr<Client> Direct(ServerProcess& server) {
    client::ConnectionOptions options;
    options.target = server.target();
    options.actor = kActor;
    return std::make_unique<Client>(options);
  }
  // A client of both, `timeout` per call.
  std::unique_ptr<Client> Multi(std::chrono::milliseconds timeout = std::chrono::seconds(5),
                                const std::string& targets = {}, client::RetryPolicy retry = {}) {
    client::ConnectionOptions options;
    options.target = targets.empty() ? Both() : targets;
    options.timeout = timeout;
    options.actor = kActor;
    options.retry = retry;
    return std::make_unique<Client>(options);
  }

  // The ids of the cells `server` stored.
  std::set<std::string> Cells(ServerProcess& server) {
    v1::ListCellsRequest request;
    request.set_page_size(1000);
    auto page = Direct(server)->ListCells(request);
    EXPECT_TRUE(page.ok()) << page.status().ToString();
    std::set<std::string> ids;
    if (page.ok()) {
      for (const auto& c : page->cells()) ids.insert(c.name().substr(std::string("cells/").size()));
    }
    return ids;
  }

  // Cell c1 with session 1 holding 12 points on `server`, and `versions`
  // solved versions; the first `activate` of them activated in order.
  void SeedCell(ServerProcess& server, int versions, int activate) {
    auto direct = Direct(server);
    ASSERT_TRUE(direct->CreateCell("c1", FloorWall()).ok());
    auto session = direct->CreateSession("cells/c1", v1::Session());
    ASSERT_TRUE(session.ok()) << session.status().ToString();
    ASSERT_EQ(session->name(), "cells/c1/sessions/1");
    v1::AddPointsRequest add;
    add.set_parent(session->name());
    AddPointsTo(&add, 12, 0);
    ASSERT_TRUE(direct->AddPoints(add).ok());
    for (int v = 1; v <= versions; ++v) {
      v1::SolveSessionRequest solve;
      solve.set_name(session->name());
      auto solved = direct->SolveSession(solve);
      ASSERT_TRUE(solved.ok()) << solved.status().ToString();
    }
    for (int v = 1; v <= activate; ++v) {
      auto activated =
          direct->ActivateCalibration("cells/c1/calibrations/" + std::to_string(v), "seed");
      ASSERT_TRUE(activated.ok()) << activated.status().ToString();
    }
  }

  int PointCount(ServerProcess& server) {
    auto session = Direct(server)->GetSession("cells/c1/sessions/1");
    EXPECT_TRUE(session.ok()) << session.status().ToString();
    return session.ok() ? static_cast<int>(session->point_count()) : -1;
  }

  RunResult Cli(const std::vector<std::string>& args, const std::string& server = {}) {
    std::vector<std::string> all = {"--server", server.empty() ? Both() : server, "--format",
                                    "json"};
    all.insert(all.end(), args.begin(), args.end());
    return CliProcess(dir_, all).Wait(std::chrono::seconds(60));
  }

  std::string dir_;
  std::vector<std::unique_ptr<ServerProcess>> servers_;
};

TEST_F(MultiServerE2e, CallsGoRoundRobinPerCallAndHostNamesWork) {
  // Host names, not addresses: each resolved by gRPC's DNS resolver.
  auto both = Multi(std::chrono::seconds(5), "localhost:" + std::to_string(A().port()) +
                                                 ",localhost:" + std::to_string(B().port()));
  EXPECT_EQ(both->targets().size(), 2u);
  for (int i = 0; i < 10; ++i) {
    auto created = both->CreateCell("c" + std::to_string(i), FloorWall());
    ASSERT_TRUE(created.ok()) << created.status().ToString();
  }
  // One client's calls alternate (it starts at a random address, so that
  // many short-lived processes spread too).
  const std::set<std::string> even = {"c0", "c2", "c4", "c6", "c8"};
  const std::set<std::string> odd = {"c1", "c3", "c5", "c7", "c9"};
  const std::set<std::string> on_a = Cells(A());
  const std::set<std::string> on_b = Cells(B());
  EXPECT_TRUE((on_a == even && on_b == odd) || (on_a == odd && on_b == even))
      << on_a.size() << " on A, " << on_b.size() << " on B";

  // Reads too: c0 is only on A, so every other GetCell finds it.
  int found = 0;
  int not_found = 0;
  for (int i = 0; i < 6; ++i) {
    auto cell = both->GetCell("cells/c0");
    if (cell.ok()) {
      ++found;
    } else {
      EXPECT_EQ(cell.status().code(), StatusCode::kNotFound) << cell.status().ToString();
      ++not_found;
    }
  }
  EXPECT_EQ(found, 3);
  EXPECT_EQ(not_found, 3);
}

TEST_F(MultiServerE2e, CallsFailOverWhenAServerIsKilledAndReturnWhenItIsBack) {
  // The same cell and session on both (separate files), so that a write to
  // cells/c1/sessions/1 works on either.
  SeedCell(A(), 0, 0);
  SeedCell(B(), 0, 0);
  constexpr auto kTimeout = std::chrono::seconds(5);
  // No retries: every call below must get through in its one pass over the
  // addresses, by failover alone (the retry policy's later passes would also
  // reach B, after a backoff).
  client::RetryPolicy no_retry;
  no_retry.max_attempts = 1;
  auto both = Multi(kTimeout, {}, no_retry);
  ASSERT_TRUE(both->WaitForConnected(std::chrono::seconds(5)));
  for (int i = 0; i < 4; ++i) {  // both channels used
    auto cell = both->GetCell("cells/c1");
    ASSERT_TRUE(cell.ok()) << i << ": " << cell.status().ToString();
  }

  const int a_points = PointCount(A());
  const int b_points = PointCount(B());
  A().Kill9();

  // Right after the kill: reads and writes with request ids (the retryable
  // calls), each succeeding through B within its deadline.
  int added_points = 0;
  std::string first_request_id;
  for (int i = 0; i < 10; ++i) {
    const auto start = Clock::now();
    auto cell = both->GetCell("cells/c1");
    ASSERT_TRUE(cell.ok()) << i << ": " << cell.status().ToString();
    v1::AddPointsRequest add;
    add.set_parent("cells/c1/sessions/1");
    add.set_request_id("failover-" + std::to_string(i));
    if (i == 0) first_request_id = add.request_id();
    AddPointsTo(&add, 1, 100 + i);
    auto added = both->AddPoints(add);
    ASSERT_TRUE(added.ok()) << i << ": " << added.status().ToString();
    EXPECT_FALSE(added->replayed());
    ++added_points;
    v1::ListSessionsRequest sessions;
    sessions.set_parent("cells/c1");
    auto listed = both->ListSessions(sessions);
    ASSERT_TRUE(listed.ok()) << i << ": " << listed.status().ToString();
    EXPECT_LT(Clock::now() - start, kTimeout) << i;
  }
  // The same request id again: answered from B's request log, nothing new.
  {
    v1::AddPointsRequest again;
    again.set_parent("cells/c1/sessions/1");
    again.set_request_id(first_request_id);
    AddPointsTo(&again, 1, 100);
    auto replay = both->AddPoints(again);
    ASSERT_TRUE(replay.ok()) << replay.status().ToString();
    EXPECT_TRUE(replay->replayed());
  }
  EXPECT_EQ(PointCount(B()), b_points + added_points);

  // CreateCell is never retried once sent; it fails over only past an
  // address whose channel is not connected, which A's is not now.
  for (int i = 0; i < 6; ++i) {
    const auto start = Clock::now();
    auto created = both->CreateCell("down" + std::to_string(i), FloorWall());
    ASSERT_TRUE(created.ok()) << i << ": " << created.status().ToString();
    EXPECT_LT(Clock::now() - start, kTimeout) << i;
  }
  EXPECT_EQ(Cells(B()).count("down0") + Cells(B()).count("down5"), 2u);

  // A back on its port and file: it gets calls again once its channel has
  // reconnected (the reconnect backoff is at most 5 s).
  std::string error;
  ASSERT_TRUE(A().Restart(&error)) << error;
  ASSERT_TRUE(A().WaitServing()) << A().stderr_text();
  EXPECT_EQ(PointCount(A()), a_points);  // it missed the writes made meanwhile
  int on_a = 0;
  const auto give_up = Clock::now() + std::chrono::seconds(20);
  for (int i = 0; on_a < 3 && Clock::now() < give_up; ++i) {
    const std::string id = "back" + std::to_string(i);
    auto created = both->CreateCell(id, FloorWall());
    ASSERT_TRUE(created.ok()) << id << ": " << created.status().ToString();
    if (Cells(A()).count(id) > 0) ++on_a;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_GE(on_a, 3);
  // Every call of the whole test succeeded; both servers served some.
  EXPECT_FALSE(Cells(A()).empty());
  EXPECT_FALSE(Cells(B()).empty());
}

TEST_F(MultiServerE2e, AllServersDownIsUnavailableWithinTheDeadline) {
  auto both = Multi(std::chrono::seconds(3));
  A().Kill9();
  B().Kill9();
  const auto start = Clock::now();
  auto cell = both->GetCell("cells/c1");
  ASSERT_FALSE(cell.ok());
  EXPECT_EQ(cell.status().code(), StatusCode::kUnavailable) << cell.status().ToString();
  EXPECT_LT(Clock::now() - start, std::chrono::seconds(4));
  auto created = both->CreateCell("c1", FloorWall());
  EXPECT_EQ(created.status().code(), StatusCode::kUnavailable) << created.status().ToString();
}

TEST_F(MultiServerE2e, WrongAddressListsAreRefusedNamingTheAddress) {
  client::ConnectionOptions options;
  for (const auto& [target, expected] : std::vector<std::pair<std::string, std::string>>{
           {"127.0.0.1:1,,127.0.0.1:2", "address 2 of 3 is empty"},
           {"127.0.0.1:1,127.0.0.1:0", "bad port \"0\""},
           {"127.0.0.1:1,127.0.0.1:http", "bad port \"http\""},
           {"127.0.0.1:1,127.0.0.1:70000", "bad port \"70000\""},
           {"h:1,H:1", "\"H:1\" is given twice"},
           {"127.0.0.1", "has no port"},
           {"::1:5", "needs brackets"},
       }) {
    options.target = target;
    Client wrong(options);
    auto cell = wrong.GetCell("cells/c1");
    ASSERT_FALSE(cell.ok()) << target;
    EXPECT_EQ(cell.status().code(), StatusCode::kInvalidArgument) << target;
    EXPECT_NE(cell.status().message().find(expected), std::string::npos)
        << target << ": " << cell.status().message();
  }
  // The list form, an IPv6 address, and a gRPC scheme target stay usable.
  options.target.clear();
  options.targets = {A().target(), "[::1]:" + std::to_string(B().port())};
  EXPECT_EQ(Client(options).targets().size(), 2u);
  options.targets.clear();
  options.target = "ipv4:" + A().target();
  EXPECT_TRUE(Client(options).GetCell("cells/nope").status().code() == StatusCode::kNotFound);
}

TEST_F(MultiServerE2e, AWatchResumesOnTheOtherServerAfterTheLastSequenceSeen) {
  // Each server's log: #1 (version 1 activated); version 2 waiting.
  SeedCell(A(), 2, 1);
  SeedCell(B(), 2, 1);
  // 15 s: how long a watch keeps trying when no server takes it (its
  // reconnect to the restarted server may wait for the channel's backoff).
  auto both = Multi(std::chrono::seconds(15));
  v1::WatchCalibrationsRequest request;
  request.set_parent("cells/c1");
  request.set_after_sequence(0);
  auto watch = both->WatchCalibrations(request, std::chrono::seconds(60));
  const bool on_a = watch->target() == A().target();
  ServerProcess& first = on_a ? A() : B();
  ServerProcess& second = on_a ? B() : A();
  v1::ActivationEvent event;
  ASSERT_TRUE(watch->Next(&event)) << watch->Finish().ToString();
  EXPECT_EQ(event.sequence(), 1);
  EXPECT_EQ(event.version(), 1);

  first.Kill9();
  // Activated on the other server while the watch is (or is about to be)
  // reopened there: its #2. The reopened stream asks for the events after #1,
  // so this one comes, and that server's own #1 does not come again.
  ASSERT_TRUE(Direct(second)->ActivateCalibration("cells/c1/calibrations/2", "after-kill").ok());
  ASSERT_TRUE(watch->Next(&event)) << watch->Finish().ToString();
  EXPECT_EQ(watch->target(), second.target());
  EXPECT_EQ(watch->resumes(), 1);
  EXPECT_EQ(event.sequence(), 2);
  EXPECT_EQ(event.version(), 2);
  EXPECT_EQ(event.previous_version(), 1);
  EXPECT_EQ(event.reason(), "after-kill");
  // And new events there as they happen.
  ASSERT_TRUE(Direct(second)->ActivateCalibration("cells/c1/calibrations/1", "back").ok());
  ASSERT_TRUE(watch->Next(&event)) << watch->Finish().ToString();
  EXPECT_EQ(event.sequence(), 3);
  EXPECT_EQ(event.reason(), "back");

  // The first server back on its port and file, the second killed: the watch
  // goes back to the first, after #3 (which that file does not have yet).
  std::string error;
  ASSERT_TRUE(first.Restart(&error)) << error;
  ASSERT_TRUE(first.WaitServing()) << first.stderr_text();
  second.Kill9();
  auto direct_first = Direct(first);
  for (const char* version : {"2", "1", "2"}) {  // its #2, #3, #4
    ASSERT_TRUE(
        direct_first
            ->ActivateCalibration(std::string("cells/c1/calibrations/") + version, "restarted")
            .ok());
  }
  ASSERT_TRUE(watch->Next(&event)) << watch->Finish().ToString();
  EXPECT_EQ(watch->target(), first.target());
  // 2, or more when a reopening found the just-killed server's channel not
  // yet told that its connection was gone.
  EXPECT_GE(watch->resumes(), 2);
  EXPECT_EQ(event.sequence(), 4);
  EXPECT_EQ(event.reason(), "restarted");
  watch->Cancel();
  EXPECT_FALSE(watch->Next(&event));
  EXPECT_EQ(watch->Finish().code(), StatusCode::kCancelled);
}

// The only file ending in `suffix` in `folder` (a CLI child's output there).
std::string OnlyFile(const std::string& folder, const std::string& suffix) {
  for (const auto& entry : std::filesystem::directory_iterator(folder)) {
    std::string path = entry.path().string();
    if (path.size() > suffix.size() &&
        path.compare(path.size() - suffix.size(), suffix.size(), suffix) == 0) {
      return path;
    }
  }
  return {};
}

TEST_F(MultiServerE2e, TheCliSpreadsFailsOverAndNamesServerInItsErrors) {
  SeedCell(A(), 2, 1);
  SeedCell(B(), 2, 1);
  // Spread: one `point import` of 2500 points sends three batches, which
  // alternate between the servers.
  const std::string csv = dir_ + "/points.csv";
  {
    v1::AddPointsRequest points;
    AddPointsTo(&points, 2500, 5);
    std::ofstream out(csv);
    out << "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n";
    out.precision(17);
    for (const auto& p : points.points()) {
      out << p.b1_p_mm().x() << "," << p.b1_p_mm().y() << "," << p.b1_p_mm().z() << ","
          << p.b2_p_mm().x() << "," << p.b2_p_mm().y() << "," << p.b2_p_mm().z() << "\n";
    }
  }
  RunResult imported = Cli({"point", "import", "--cell", "c1", "--session", "1", csv});
  ASSERT_EQ(imported.exit_code, 0) << imported.err;
  const int a_points = PointCount(A());
  const int b_points = PointCount(B());
  EXPECT_EQ(a_points + b_points, 12 + 12 + 2500);
  EXPECT_GT(a_points, 12);
  EXPECT_GT(b_points, 12);

  // A watch through A,B: the first server's #1; that server killed; the
  // other's #2, activated after the kill.
  const std::string watch_dir = dir_ + "/watch";
  ASSERT_EQ(mkdir(watch_dir.c_str(), 0755), 0);
  CliProcess watch(watch_dir, {"--server", Both(), "--format", "json", "watch", "--cell", "c1",
                               "--after-sequence", "0", "--count", "2"});
  ASSERT_TRUE(watch.WaitStderr("watching cells/c1 on ", std::chrono::seconds(20)));
  const std::string err_text = testing::ReadAll(OnlyFile(watch_dir, ".err"));
  const bool on_a = err_text.find("on " + A().target() + " ") != std::string::npos;
  ServerProcess& first = on_a ? A() : B();
  ServerProcess& second = on_a ? B() : A();
  const auto until = Clock::now() + std::chrono::seconds(20);
  while (testing::ReadAll(OnlyFile(watch_dir, ".out")).find('\n') == std::string::npos &&
         Clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  first.Kill9();
  ASSERT_TRUE(Direct(second)->ActivateCalibration("cells/c1/calibrations/2", "after-kill").ok());
  RunResult watched = watch.Wait(std::chrono::seconds(30));
  ASSERT_EQ(watched.exit_code, 0) << watched.err;
  EXPECT_NE(watched.err.find("resumed cells/c1 on " + second.target()), std::string::npos)
      << watched.err;
  std::istringstream lines(watched.out);
  std::string line;
  ASSERT_TRUE(std::getline(lines, line));
  EXPECT_EQ(json::parse(line)["sequence"], 1);
  ASSERT_TRUE(std::getline(lines, line));
  EXPECT_EQ(json::parse(line)["sequence"], 2);
  EXPECT_EQ(json::parse(line)["reason"], "after-kill");

  // One server is down: reads and writes with a request id succeed through
  // the other, whichever address each process starts at.
  const int second_points = PointCount(second);
  for (int i = 0; i < 4; ++i) {
    RunResult listed = Cli({"cell", "list"});
    ASSERT_EQ(listed.exit_code, 0) << listed.err;
    EXPECT_NE(listed.out.find("cells/c1"), std::string::npos) << listed.out;
    RunResult added = Cli({"point", "add", "--cell", "c1", "--session", "1", "--p1", "1,2,3",
                           "--p2", "4,5,6", "--request-id", "cli-failover-" + std::to_string(i)});
    ASSERT_EQ(added.exit_code, 0) << added.err;
  }
  EXPECT_EQ(PointCount(second), second_points + 4);

  // Wrong lists: exit 2, naming --server and the address.
  for (const auto& [value, expected] : std::vector<std::pair<std::string, std::string>>{
           {"127.0.0.1:1,,127.0.0.1:2",
            "--server \"127.0.0.1:1,,127.0.0.1:2\": address 2 of 3 "
            "is empty"},
           {"127.0.0.1:1,127.0.0.1:99999",
            "--server \"127.0.0.1:1,127.0.0.1:99999\": address 2 "
            "of 2: \"127.0.0.1:99999\": bad port \"99999\""},
           {"h:1,h:2,h:1", "address 3 of 3: \"h:1\" is given twice"},
       }) {
    RunResult wrong = Cli({"cell", "list"}, value);
    EXPECT_EQ(wrong.exit_code, 2) << value << ": " << wrong.err;
    EXPECT_NE(wrong.err.find(expected), std::string::npos) << value << ": " << wrong.err;
  }
  setenv("HANDCLASP_SERVER", "h:1,", 1);
  RunResult from_env = CliProcess(dir_, {"cell", "list"}).Wait(std::chrono::seconds(30));
  unsetenv("HANDCLASP_SERVER");
  EXPECT_EQ(from_env.exit_code, 2) << from_env.err;
  EXPECT_NE(from_env.err.find("--server (from $HANDCLASP_SERVER) \"h:1,\": address 2 of 2 is "
                              "empty"),
            std::string::npos)
      << from_env.err;
}

}  // namespace
}  // namespace handclasp
