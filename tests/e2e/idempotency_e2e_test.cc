// Exactly once through the real server: handclaspd on a loopback port with a
// fresh SQLite file, the real client library and the real `handclasp`.
//   - A lost answer (LostAnswerProxy cuts the connection when the answer
//     starts, after the server committed) of each of the retryable writes is
//     retried by the client library with the same request id and lands once.
//   - A retry after a lost answer AND a crash of the server (kill -9,
//     restart) still returns the first result: the request log is in the
//     write's transaction.
//   - A replayed SolveSession does not solve again; a reused id with other
//     content is INVALID_ARGUMENT naming the id and the field; a request id
//     over the limit is INVALID_ARGUMENT naming request_id; both write nothing.
//   - ESTIMATOR_UNSPECIFIED runs what the CLI's default runs (AUTO).
//   - `handclasp recalibrate` re-run with the same job id, or the same command
//     on the same data, stores one version and one activation, also when the
//     first run lost its answers.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "client/lib/client.h"
#include "db/store.h"
#include "tests/e2e/cli_process.h"
#include "tests/e2e/floor_wall_points.h"
#include "tests/e2e/lost_answer_proxy.h"
#include "tests/e2e/reliability_util.h"
#include "tests/e2e/server_fixture.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using nlohmann::json;
using testing::AddPointsTo;
using testing::LostAnswerProxy;
using testing::RunResult;
using testing::ServerProcess;

constexpr const char* kCell = "cells/c1";

class IdempotencyE2e : public testing::ServerFixture {
 protected:
  IdempotencyE2e() : ServerFixture("idem-e2e", "var/handclasp.db") {}
  void SetUp() override {
    ServerFixture::SetUp();
    if (HasFatalFailure()) return;
    client_ =
        testing::MakeQuickReconnectClient(server_->target(), "idem-e2e", std::chrono::seconds(10));
    proxy_ = std::make_unique<LostAnswerProxy>(server_->port());
    ASSERT_TRUE(proxy_->ok());
    // The library's own retry policy (3 attempts), through the proxy.
    proxied_ =
        testing::MakeQuickReconnectClient(proxy_->target(), "idem-e2e", std::chrono::seconds(10));
  }
  void TearDown() override {
    proxied_.reset();
    proxy_.reset();
    client_.reset();
    ServerFixture::TearDown();
  }

  // Cell `cell` (floor:wall) and an open session with `n` points.
  std::string CellWithPoints(const std::string& cell, int n) {
    v1::Cell c;
    c.mutable_robot1()->set_mount("floor");
    c.mutable_robot2()->set_mount("wall");
    const auto created = client_->CreateCell(cell, c);
    EXPECT_TRUE(created.ok()) << created.status().ToString();
    auto session = client_->CreateSession("cells/" + cell, v1::Session());
    EXPECT_TRUE(session.ok()) << session.status().message();
    if (!session.ok()) return {};
    AddPoints(session->name(), n, 0);
    return session->name();
  }
  void AddPoints(const std::string& session, int n, int salt) {
    v1::AddPointsRequest add;
    add.set_parent(session);
    AddPointsTo(&add, n, salt);
    auto added = client_->AddPoints(add);
    EXPECT_TRUE(added.ok()) << added.status().message();
  }
  // How many audit events of each action the cell has.
  std::map<std::string, int> Audit(const std::string& cell = kCell) {
    std::map<std::string, int> actions;
    v1::ListAuditEventsRequest request;
    request.set_parent(cell);
    request.set_page_size(1000);
    auto page = client_->ListAuditEvents(request);
    EXPECT_TRUE(page.ok()) << page.status().message();
    if (page.ok()) {
      for (const auto& e : page->events()) ++actions[e.action()];
    }
    return actions;
  }
  int Versions(const std::string& cell = kCell) {
    std::vector<v1::Calibration> all;
    EXPECT_TRUE(testing::ListAllCalibrations(*client_, cell, &all).ok());
    return static_cast<int>(all.size());
  }
  int Sessions(const std::string& cell = kCell) {
    v1::ListSessionsRequest request;
    request.set_parent(cell);
    auto page = client_->ListSessions(request);
    EXPECT_TRUE(page.ok());
    return page.ok() ? page->sessions_size() : -1;
  }

  // handclasp --server TARGET --format json ARGS...
  RunResult Cli(const std::vector<std::string>& args, const std::string& target = {}) {
    std::vector<std::string> all = {"--server", target.empty() ? server_->target() : target,
                                    "--format", "json"};
    all.insert(all.end(), args.begin(), args.end());
    return testing::CliProcess(dir_, all).Wait(std::chrono::seconds(60));
  }

  std::unique_ptr<Client> client_;
  std::unique_ptr<LostAnswerProxy> proxy_;
  std::unique_ptr<Client> proxied_;
};

TEST_F(IdempotencyE2e, ALostAnswerOfEachWriteIsRetriedAndLandsOnce) {
  const std::string session = CellWithPoints("c1", 12);
  ASSERT_FALSE(session.empty());
  int64_t lost = 0;
  // Each call below loses its first answer (checked after the call); the
  // library retries with the same request id and must get the first call's
  // result.
  auto armed = [&] {
    proxy_->LoseNextAnswer();
    ++lost;
  };

  armed();
  auto opened = proxied_->CreateSession(kCell, v1::Session());
  ASSERT_TRUE(opened.ok()) << opened.status().message();
  EXPECT_EQ(proxy_->answers_lost(), lost);
  EXPECT_EQ(opened->name(), "cells/c1/sessions/2");
  EXPECT_EQ(Sessions(), 2);

  armed();
  v1::AddPointsRequest add;
  add.set_parent(opened->name());
  AddPointsTo(&add, 3, 1);
  auto added = proxied_->AddPoints(add);
  ASSERT_TRUE(added.ok()) << added.status().message();
  EXPECT_EQ(proxy_->answers_lost(), lost);
  EXPECT_TRUE(added->replayed());
  EXPECT_EQ(client_->GetSession(opened->name())->point_count(), 3);

  armed();
  const std::string point = session + "/points/12";
  auto excluded = proxied_->ExcludePoint(point, "bumped");
  ASSERT_TRUE(excluded.ok()) << excluded.status().message();
  EXPECT_EQ(proxy_->answers_lost(), lost);
  EXPECT_TRUE(excluded->excluded());

  armed();
  v1::SolveSessionRequest solve;
  solve.set_name(session);
  auto v1c = proxied_->SolveSession(solve);
  ASSERT_TRUE(v1c.ok()) << v1c.status().message();
  EXPECT_EQ(proxy_->answers_lost(), lost);
  EXPECT_EQ(v1c->version(), 1);
  EXPECT_EQ(v1c->points_used(), 11);
  EXPECT_EQ(Versions(), 1);

  armed();
  auto activated = proxied_->ActivateCalibration(v1c->name(), "first");
  ASSERT_TRUE(activated.ok()) << activated.status().message();
  EXPECT_EQ(proxy_->answers_lost(), lost);
  EXPECT_EQ(activated->state(), v1::ACTIVE);

  auto v2c = client_->SolveSession(solve);
  ASSERT_TRUE(v2c.ok()) << v2c.status().message();
  armed();
  auto rejected = proxied_->RejectCalibration(v2c->name(), "not needed");
  ASSERT_TRUE(rejected.ok()) << rejected.status().message();
  EXPECT_EQ(proxy_->answers_lost(), lost);
  EXPECT_EQ(rejected->state(), v1::REJECTED);

  armed();
  auto closed = proxied_->CloseSession(opened->name());
  ASSERT_TRUE(closed.ok()) << closed.status().message();
  EXPECT_EQ(proxy_->answers_lost(), lost);
  EXPECT_EQ(closed->state(), v1::Session::CLOSED);

  EXPECT_EQ(proxy_->answers_lost(), 7);
  EXPECT_EQ(Versions(), 2);
  const auto audit = Audit();
  EXPECT_EQ(audit.at("CreateSession"), 2);  // the fixture's and the one retried
  EXPECT_EQ(audit.at("AddPoints"), 2);
  EXPECT_EQ(audit.at("ExcludePoint"), 1);
  EXPECT_EQ(audit.at("CreateCalibration"), 2);
  EXPECT_EQ(audit.at("ActivateCalibration"), 1);
  EXPECT_EQ(audit.at("RejectCalibration"), 1);
  EXPECT_EQ(audit.at("CloseSession"), 1);
}

TEST_F(IdempotencyE2e, ARetryAfterALostAnswerAndAServerCrashReturnsTheFirstResult) {
  const std::string session = CellWithPoints("c1", 12);
  client::RetryPolicy once;
  once.max_attempts = 1;
  auto no_retry = testing::MakeQuickReconnectClient(proxy_->target(), "idem-e2e",
                                                    std::chrono::seconds(10), once);

  // The answers are lost, the calls did land.
  v1::SolveSessionRequest solve;
  solve.set_name(session);
  solve.set_label("nightly");
  solve.set_request_id("job-7-solve");
  proxy_->LoseNextAnswer();
  auto lost_solve = no_retry->SolveSession(solve);
  ASSERT_EQ(lost_solve.status().code(), StatusCode::kUnavailable) << lost_solve.status().message();
  proxy_->LoseNextAnswer();
  auto lost_activate =
      no_retry->ActivateCalibration("cells/c1/calibrations/1", "nightly", "job-7-activate");
  ASSERT_EQ(lost_activate.status().code(), StatusCode::kUnavailable);
  no_retry.reset();

  // The server dies before anyone asks again.
  proxied_.reset();
  client_.reset();
  server_->Kill9();
  std::string error;
  ASSERT_TRUE(server_->Restart(&error)) << error;
  ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
  client_ =
      testing::MakeQuickReconnectClient(server_->target(), "idem-e2e", std::chrono::seconds(10));

  auto again = client_->SolveSession(solve);
  ASSERT_TRUE(again.ok()) << again.status().message();
  EXPECT_EQ(again->version(), 1);
  EXPECT_EQ(again->state(), v1::ACTIVE);  // as it is now
  auto activated =
      client_->ActivateCalibration("cells/c1/calibrations/1", "nightly", "job-7-activate");
  ASSERT_TRUE(activated.ok()) << activated.status().message();
  EXPECT_EQ(activated->state(), v1::ACTIVE);
  EXPECT_EQ(Versions(), 1);
  EXPECT_EQ(Audit()["ActivateCalibration"], 1);
}

TEST_F(IdempotencyE2e, AReplayedSolveDoesNotSolveAgain) {
  const std::string session = CellWithPoints("c1", 12);
  v1::SolveSessionRequest solve;
  solve.set_name(session);
  solve.set_request_id("solve-once");
  auto first = client_->SolveSession(solve);
  ASSERT_TRUE(first.ok()) << first.status().message();
  ASSERT_EQ(first->points_used(), 12);
  // Since then 10 of the 12 points were excluded: a solve now fails (2
  // points, floor:wall needs 3). The retry, spelled with the default
  // estimator made explicit (the same request), is answered from the log.
  for (int p = 1; p <= 10; ++p) {
    ASSERT_TRUE(client_->ExcludePoint(session + "/points/" + std::to_string(p), "moved").ok());
  }
  solve.mutable_options()->set_estimator(v1::AUTO);
  auto replay = client_->SolveSession(solve);
  ASSERT_TRUE(replay.ok()) << replay.status().message();
  EXPECT_EQ(replay->name(), first->name());
  EXPECT_EQ(replay->points_used(), 12);
  EXPECT_EQ(replay->point_set().sha256(), first->point_set().sha256());
  EXPECT_EQ(replay->create_time().seconds(), first->create_time().seconds());
  EXPECT_EQ(replay->create_time().nanos(), first->create_time().nanos());
  EXPECT_EQ(Versions(), 1);
  EXPECT_EQ(Audit()["CreateCalibration"], 1);
  // validate_only ignores the id: it solves, and fails, storing nothing.
  solve.set_validate_only(true);
  EXPECT_EQ(client_->SolveSession(solve).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(Versions(), 1);
}

TEST_F(IdempotencyE2e, AReusedIdOrAnIdOverTheLimitIsRefusedAndWritesNothing) {
  const std::string session = CellWithPoints("c1", 12);
  v1::SolveSessionRequest solve;
  solve.set_name(session);
  ASSERT_TRUE(client_->SolveSession(solve).ok());
  ASSERT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/1", "first", "act-1").ok());
  const auto before = Audit();

  auto other_reason = client_->ActivateCalibration("cells/c1/calibrations/1", "second", "act-1");
  EXPECT_EQ(other_reason.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(other_reason.status().message().find("request_id 'act-1'"), std::string::npos)
      << other_reason.status().message();
  EXPECT_NE(other_reason.status().message().find("reason differs"), std::string::npos)
      << other_reason.status().message();

  solve.set_request_id("act-1");
  auto other_method = client_->SolveSession(solve);
  EXPECT_EQ(other_method.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(other_method.status().message().find("for ActivateCalibration"), std::string::npos)
      << other_method.status().message();

  const std::string long_id(db::kMaxRequestIdLength + 1, 'x');
  const std::vector<std::pair<std::string, Status>> too_long = {
      {"CreateSession", client_->CreateSession(kCell, v1::Session(), long_id).status()},
      {"CloseSession", client_->CloseSession(session, long_id).status()},
      {"ExcludePoint", client_->ExcludePoint(session + "/points/1", "x", long_id).status()},
      {"SolveSession",
       [&] {
         v1::SolveSessionRequest r;
         r.set_name(session);
         r.set_request_id(long_id);
         return client_->SolveSession(r).status();
       }()},
      {"ActivateCalibration",
       client_->ActivateCalibration("cells/c1/calibrations/1", "x", long_id).status()},
      {"RejectCalibration",
       client_->RejectCalibration("cells/c1/calibrations/1", "x", long_id).status()},
  };
  for (const auto& [method, status] : too_long) {
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument) << method;
    EXPECT_NE(status.message().find("request_id is longer than 128 characters"), std::string::npos)
        << method << ": " << status.message();
  }
  EXPECT_EQ(Audit(), before);
  EXPECT_EQ(Versions(), 1);
  EXPECT_EQ(Sessions(), 1);
}

TEST_F(IdempotencyE2e, AnUnspecifiedEstimatorRunsTheCliDefault) {
  for (const auto& [cell, n] : std::vector<std::pair<std::string, int>>{{"c1", 12}, {"c2", 5}}) {
    SCOPED_TRACE(cell + " with " + std::to_string(n) + " points");
    const std::string session = CellWithPoints(cell, n);
    v1::SolveSessionRequest unspecified;
    unspecified.set_name(session);
    auto api = client_->SolveSession(unspecified);
    ASSERT_TRUE(api.ok()) << api.status().message();
    v1::SolveSessionRequest automatic = unspecified;
    automatic.mutable_options()->set_estimator(v1::AUTO);
    automatic.set_validate_only(true);
    auto with_auto = client_->SolveSession(automatic);
    ASSERT_TRUE(with_auto.ok()) << with_auto.status().message();
    const RunResult cli = Cli({"solve", "--cell", cell, "--session", session, "--validate-only"});
    ASSERT_EQ(cli.exit_code, 0) << cli.err;
    const json j = json::parse(cli.out);

    // 12 points leave room to find outliers: ROBUST; 5 (floor:wall needs 3)
    // do not: OPTIMAL.
    EXPECT_EQ(api->estimator(), n == 12 ? v1::ROBUST : v1::OPTIMAL);
    EXPECT_EQ(api->options().estimator(), v1::AUTO);  // stored as given, resolved
    EXPECT_EQ(with_auto->estimator(), api->estimator());
    EXPECT_EQ(j["estimator"], n == 12 ? "robust" : "optimal");
    for (int k = 0; k < 9; ++k) {
      EXPECT_EQ(api->b1_r_b2().matrix_row_major(k), with_auto->b1_r_b2().matrix_row_major(k));
    }
    EXPECT_DOUBLE_EQ(j["translation_mm"][0].get<double>(), api->b1_t_b2_mm().x());
    EXPECT_DOUBLE_EQ(j["rms_residual_mm"].get<double>(), api->rms_mm());
  }
}

TEST_F(IdempotencyE2e, RecalibrateTwiceWithOneJobIdStoresOneVersionAndOneActivation) {
  const std::string session = CellWithPoints("c1", 12);
  const std::vector<std::string> job = {"recalibrate", "--cell",     "c1",       "--session",
                                        session,       "--activate", "--job-id", "nightly-17"};
  RunResult first = Cli(job);
  ASSERT_EQ(first.exit_code, 0) << first.err;
  RunResult second = Cli(job);
  ASSERT_EQ(second.exit_code, 0) << second.err;
  const json a = json::parse(first.out);
  const json b = json::parse(second.out);
  EXPECT_EQ(a["version"], 1);
  EXPECT_EQ(b["version"], 1);
  EXPECT_EQ(b["verdict"], "ACTIVATED");
  EXPECT_EQ(b["state"], "ACTIVE");
  EXPECT_EQ(b["reason"], a["reason"]);
  EXPECT_EQ(b["job_id"], "nightly-17");
  EXPECT_EQ(Versions(), 1);
  EXPECT_EQ(Audit()["ActivateCalibration"], 1);

  // Without --job-id the same command on the same data is the same job...
  const std::vector<std::string> derived = {"recalibrate", "--cell", "c1",
                                            "--session",   session,  "--activate"};
  RunResult third = Cli(derived);
  ASSERT_EQ(third.exit_code, 0) << third.err;
  RunResult fourth = Cli(derived);
  ASSERT_EQ(fourth.exit_code, 0) << fourth.err;
  EXPECT_EQ(json::parse(third.out)["version"], 2);
  EXPECT_EQ(json::parse(fourth.out)["version"], 2);
  EXPECT_EQ(json::parse(fourth.out)["active_before"], 1);  // when version 2 was stored
  EXPECT_EQ(Versions(), 2);
  EXPECT_EQ(Audit()["ActivateCalibration"], 2);
  // ...and new points make a new one.
  AddPoints(session, 2, 9);
  RunResult fifth = Cli(derived);
  ASSERT_EQ(fifth.exit_code, 0) << fifth.err;
  EXPECT_EQ(json::parse(fifth.out)["version"], 3);
  EXPECT_EQ(Audit()["ActivateCalibration"], 3);
}

TEST_F(IdempotencyE2e, RecalibrateReRunAfterItsAnswersWereLostLandsOnce) {
  const std::string session = CellWithPoints("c1", 12);
  const std::vector<std::string> job = {"recalibrate", "--cell",     "c1",       "--session",
                                        session,       "--activate", "--job-id", "after-crash"};
  // The job's calls: SolveSession (1), GetCalibration active at its create
  // time (2, NOT_FOUND: the first calibration), ActivateCalibration (3).
  // From the activation on every answer is lost: the job gives up (exit 5,
  // unavailable) although the activation landed.
  proxy_->LoseAnswers(3, -1);
  RunResult lost = Cli(job, proxy_->target());
  EXPECT_EQ(lost.exit_code, 5) << lost.out << lost.err;
  EXPECT_GE(proxy_->answers_lost(), 1);
  EXPECT_EQ(Audit()["ActivateCalibration"], 1);

  RunResult rerun = Cli(job);
  ASSERT_EQ(rerun.exit_code, 0) << rerun.err;
  const json report = json::parse(rerun.out);
  EXPECT_EQ(report["verdict"], "ACTIVATED");
  EXPECT_EQ(report["version"], 1);
  EXPECT_EQ(Versions(), 1);
  EXPECT_EQ(Audit()["ActivateCalibration"], 1);
  EXPECT_EQ(Audit()["CreateCalibration"], 1);
}

}  // namespace
}  // namespace handclasp
