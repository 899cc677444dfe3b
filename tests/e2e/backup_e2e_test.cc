// `handclaspd backup` and `handclaspd verify-store` on the real server's
// file: a backup taken while a writer thread adds points through the client
// library holds every batch acknowledged before the backup started, verifies
// clean, and a server started on it serves the same history; a copy changed
// behind the store's back (triggers dropped, a point or an activation
// rewritten with raw SQL) fails verify naming what was changed.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "tests/e2e/plant_util.h"
#include "tests/e2e/reliability_util.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using testing::CommandResult;
using testing::RunCommand;
using testing::ServerProcess;

// Runs SQL on a file with the C API (no server running on it).
std::string ExecSql(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  sqlite3_open(path.c_str(), &db);
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  std::string message = rc == SQLITE_OK ? "" : (error != nullptr ? error : "error");
  sqlite3_free(error);
  sqlite3_close(db);
  return message;
}

class BackupE2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    db_path_ = dir_ + "/var/handclasp.db";
    server_ = StartOn(db_path_);
    ASSERT_TRUE(server_ != nullptr);
    client_ = MakeClient(*server_);
  }

  void TearDown() override {
    client_.reset();
    server_.reset();
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  std::unique_ptr<ServerProcess> StartOn(const std::string& db) {
    auto server = std::make_unique<ServerProcess>(dir_, db);
    std::string error;
    if (!server->Start(&error) || !server->WaitServing()) {
      ADD_FAILURE() << "server on " << db << ": " << error;
      return nullptr;
    }
    return server;
  }

  static std::unique_ptr<Client> MakeClient(const ServerProcess& server) {
    ConnectionOptions options;
    options.target = server.target();
    options.actor = "backup-test";
    return std::make_unique<Client>(options);
  }

  // A cell with a history: 3 versions, two activations, one rejection.
  std::string MakeHistory() {
    v1::Cell cell;
    cell.mutable_robot1()->set_mount("floor");
    cell.mutable_robot2()->set_mount("wall");
    EXPECT_TRUE(client_->CreateCell("c1", cell).ok());
    auto session = client_->CreateSession("cells/c1", v1::Session());
    EXPECT_TRUE(session.ok());
    EXPECT_TRUE(client_->AddPoints(testing::PlantPoints(session->name(), 12, 0)).ok());
    v1::SolveSessionRequest solve;
    solve.set_name(session->name());
    for (int i = 0; i < 3; ++i) EXPECT_TRUE(client_->SolveSession(solve).ok());
    EXPECT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/1", "first").ok());
    EXPECT_TRUE(client_->RejectCalibration("cells/c1/calibrations/2", "not needed").ok());
    EXPECT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/3", "second").ok());
    return session->name();
  }

  CommandResult Handclaspd(const std::vector<std::string>& args) {
    return RunCommand(dir_, HANDCLASPD_PATH, args);
  }

  std::string dir_;
  std::string db_path_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Client> client_;
};

TEST_F(BackupE2eTest, BackupUnderWriteLoadHoldsEveryAcknowledgedWriteAndServesTheSameHistory) {
  const std::string history_session = MakeHistory();
  // Bulk, so that the copy takes many small steps while the writer runs.
  auto session = client_->CreateSession("cells/c1", v1::Session());
  ASSERT_TRUE(session.ok());
  for (int b = 0; b < 4; ++b) {
    ASSERT_TRUE(client_->AddPoints(testing::PlantPoints(session->name(), 5000, 100 + b)).ok());
  }

  // The writer: batches of 20 points through the real client, each
  // acknowledged batch recorded with its point ids.
  struct Batch {
    int salt;
    std::vector<std::string> names;
  };
  std::mutex mu;
  std::vector<Batch> acked;  // guarded by mu
  std::atomic<bool> stop{false};
  std::atomic<int> failures{0};
  std::thread writer([&] {
    auto writer_client = MakeClient(*server_);
    for (int salt = 1000; !stop.load(); ++salt) {
      auto added = writer_client->AddPoints(testing::PlantPoints(session->name(), 20, salt));
      if (!added.ok()) {
        ++failures;
        continue;
      }
      std::lock_guard<std::mutex> lock(mu);
      Batch batch{salt, {}};
      for (const auto& p : added->points()) batch.names.push_back(p.name());
      acked.push_back(std::move(batch));
    }
  });
  auto acked_count = [&] {
    std::lock_guard<std::mutex> lock(mu);
    return acked.size();
  };
  while (acked_count() < 10) std::this_thread::sleep_for(std::chrono::milliseconds(5));

  const size_t acked_before = acked_count();
  const std::string copy = dir_ + "/backup/copy.db";
  std::filesystem::create_directories(dir_ + "/backup");
  const CommandResult backup = Handclaspd(
      {"backup", "--db", db_path_, "--to", copy, "--pages-per-step", "8", "--step-sleep-ms", "2"});
  const size_t acked_after = acked_count();
  stop = true;
  writer.join();
  ASSERT_EQ(backup.exit_code, 0) << backup.out << backup.err;
  EXPECT_EQ(failures.load(), 0);
  // The server kept acknowledging writes while the copy was made.
  EXPECT_GT(acked_after, acked_before) << backup.out;
  EXPECT_FALSE(std::filesystem::exists(copy + ".partial"));

  const CommandResult verify = Handclaspd({"verify-store", "--db", copy, "--format", "json"});
  ASSERT_EQ(verify.exit_code, 0) << verify.out << verify.err;
  const nlohmann::json report = nlohmann::json::parse(verify.out);
  EXPECT_TRUE(report["clean"].get<bool>());
  EXPECT_EQ(report["calibrations"], 3);
  EXPECT_EQ(report["activations"], 2);

  // A server on the copy.
  auto copy_server = StartOn(copy);
  ASSERT_TRUE(copy_server != nullptr);
  auto copy_client = MakeClient(*copy_server);
  std::vector<v1::Point> copy_points;
  ASSERT_TRUE(testing::ListAllPoints(*copy_client, session->name(), &copy_points).ok());
  std::set<std::string> copy_names;
  for (const auto& p : copy_points) copy_names.insert(p.name());
  std::vector<v1::Point> live_points;
  ASSERT_TRUE(testing::ListAllPoints(*client_, session->name(), &live_points).ok());
  {
    std::lock_guard<std::mutex> lock(mu);
    for (size_t b = 0; b < acked_before; ++b) {
      for (const std::string& name : acked[b].names) {
        EXPECT_EQ(copy_names.count(name), 1u) << name << " acknowledged before the backup";
      }
    }
  }
  // The copy is a prefix of the live session (one snapshot), point for point.
  ASSERT_LE(copy_points.size(), live_points.size());
  for (size_t i = 0; i < copy_points.size(); ++i) {
    EXPECT_EQ(copy_points[i].SerializeAsString(), live_points[i].SerializeAsString()) << i;
  }
  // The same history: every calibration and the active one, byte for byte.
  std::vector<v1::Calibration> live_history, copy_history;
  ASSERT_TRUE(testing::ListAllCalibrations(*client_, "cells/c1", &live_history).ok());
  ASSERT_TRUE(testing::ListAllCalibrations(*copy_client, "cells/c1", &copy_history).ok());
  ASSERT_EQ(copy_history.size(), live_history.size());
  for (size_t i = 0; i < live_history.size(); ++i) {
    EXPECT_EQ(copy_history[i].SerializeAsString(), live_history[i].SerializeAsString())
        << live_history[i].name();
  }
  auto active = copy_client->GetCalibration("cells/c1/calibrations/active");
  ASSERT_TRUE(active.ok());
  EXPECT_EQ(active->version(), 3);
}

TEST_F(BackupE2eTest, BackupRefusesToOverwriteAndNamesAMissingSource) {
  MakeHistory();
  const std::string copy = dir_ + "/copy.db";
  ASSERT_EQ(Handclaspd({"backup", "--db", db_path_, "--to", copy}).exit_code, 0);
  const CommandResult again = Handclaspd({"backup", "--db", db_path_, "--to", copy});
  EXPECT_EQ(again.exit_code, 2);
  EXPECT_NE(again.err.find("exists"), std::string::npos) << again.err;
  const CommandResult missing = Handclaspd({"backup", "--db", dir_ + "/nope.db", "--to", copy});
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.err.find("nope.db"), std::string::npos) << missing.err;
}

TEST_F(BackupE2eTest, VerifyNamesTheCalibrationWhosePointWasChanged) {
  const std::string session = MakeHistory();
  const std::string copy = dir_ + "/copy.db";
  ASSERT_EQ(Handclaspd({"backup", "--db", db_path_, "--to", copy}).exit_code, 0);
  ASSERT_EQ(Handclaspd({"verify-store", "--db", copy}).exit_code, 0);

  // Point 3 of session 1 moved by 1 mm, behind the store's back.
  ASSERT_EQ(ExecSql(copy,
                    "DROP TRIGGER points_no_update; "
                    "UPDATE points SET p1_x = p1_x + 1 WHERE cell_id = 'c1' AND session_id = 1 "
                    "AND id = 3;"),
            "");
  const CommandResult verify = Handclaspd({"verify-store", "--db", copy, "--format", "json"});
  EXPECT_EQ(verify.exit_code, 3) << verify.out << verify.err;
  const nlohmann::json report = nlohmann::json::parse(verify.out);
  EXPECT_FALSE(report["clean"].get<bool>());
  std::set<std::string> named;
  for (const auto& f : report["findings"]) {
    EXPECT_EQ(f["check"], "point_set_sha256") << f.dump();
    named.insert(f["resource"].get<std::string>());
  }
  // All three versions were solved from that point.
  EXPECT_EQ(named, (std::set<std::string>{"cells/c1/calibrations/1", "cells/c1/calibrations/2",
                                          "cells/c1/calibrations/3"}));
  const CommandResult text = Handclaspd({"verify-store", "--db", copy});
  EXPECT_NE(text.out.find("FINDING point_set_sha256 cells/c1/calibrations/1"), std::string::npos)
      << text.out;
}

TEST_F(BackupE2eTest, VerifyNamesABrokenActivationChain) {
  MakeHistory();
  const std::string copy = dir_ + "/copy.db";
  ASSERT_EQ(Handclaspd({"backup", "--db", db_path_, "--to", copy}).exit_code, 0);
  // The second activation claims another predecessor, and version 2 (which
  // was rejected) is made the active one.
  ASSERT_EQ(ExecSql(copy,
                    "DROP TRIGGER activations_no_update; "
                    "UPDATE activations SET previous_version = 2, version = 2 "
                    "WHERE cell_id = 'c1' AND seq = 2;"),
            "");
  const CommandResult verify = Handclaspd({"verify-store", "--db", copy, "--format", "json"});
  EXPECT_EQ(verify.exit_code, 3) << verify.out << verify.err;
  const nlohmann::json report = nlohmann::json::parse(verify.out);
  std::multiset<std::string> checks;
  for (const auto& f : report["findings"]) {
    checks.insert(f["check"].get<std::string>() + " " + f["resource"].get<std::string>());
  }
  EXPECT_EQ(checks.count("activation_chain cells/c1 activation 2"), 2u) << verify.out;
  EXPECT_EQ(checks.count("activation_chain cells/c1/calibrations/2"), 1u) << verify.out;
}

}  // namespace
}  // namespace handclasp
