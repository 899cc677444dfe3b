// The Prometheus endpoint and the JSON log of the real handclaspd: known
// calls through the client library, then /metrics scraped with a plain
// socket and the exact counter values checked; every log line parsed as JSON.
#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>

#include "client/lib/client.h"
#include "tests/e2e/plant_util.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using testing::ParseSamples;
using testing::Sample;
using testing::ServerProcess;
using testing::Value;

constexpr const char* kService = "handclasp.v1.HandclaspService";
// An actor with the characters a JSON string must escape (metadata values
// cannot hold control characters, so quotes and backslashes it is).
constexpr const char* kActor = "line \"3\" \\ pc";

std::map<std::string, std::string> Call(const std::string& method,
                                        const std::string& code = std::string()) {
  std::map<std::string, std::string> labels = {
      {"grpc_service", kService}, {"grpc_method", method}, {"grpc_type", "unary"}};
  if (!code.empty()) labels["grpc_code"] = code;
  return labels;
}

class MetricsE2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    server_ = std::make_unique<ServerProcess>(dir_, dir_ + "/var/handclasp.db");
    server_->set_extra_args({"--metrics-listen", "127.0.0.1:0", "--log-format", "json"});
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
    const std::string out = server_->stdout_text();
    const std::string marker = "metrics at http://127.0.0.1:";
    const size_t at = out.find(marker);
    ASSERT_NE(at, std::string::npos) << out;
    metrics_port_ = std::atoi(out.c_str() + at + marker.size());
    ASSERT_GT(metrics_port_, 0) << out;
    ConnectionOptions options;
    options.target = server_->target();
    options.actor = kActor;
    client_ = std::make_unique<Client>(options);
  }

  void TearDown() override {
    client_.reset();
    server_.reset();
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  std::vector<Sample> Scrape() {
    const std::string body = testing::HttpGet(metrics_port_, "/metrics");
    EXPECT_FALSE(body.empty()) << "no answer from /metrics on port " << metrics_port_;
    return ParseSamples(body);
  }

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Client> client_;
  int metrics_port_ = 0;
};

TEST_F(MetricsE2eTest, CountsKnownCallsExactly) {
  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  ASSERT_TRUE(client_->CreateCell("c1", cell).ok());
  ASSERT_TRUE(client_->CreateCell("c2", cell).ok());  // never calibrated
  auto session = client_->CreateSession("cells/c1", v1::Session());
  ASSERT_TRUE(session.ok()) << session.status().message();
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(client_->GetCell("cells/c1").ok());
  EXPECT_EQ(client_->GetCell("cells/nope").status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(client_->AddPoints(testing::PlantPoints(session->name(), 8, 1)).ok());
  ASSERT_TRUE(client_->AddPoints(testing::PlantPoints(session->name(), 5, 2)).ok());

  std::vector<Sample> s = Scrape();
  EXPECT_EQ(Value(s, "grpc_server_started_total", Call("GetCell")), 4.0);
  EXPECT_EQ(Value(s, "grpc_server_handled_total", Call("GetCell", "OK")), 3.0);
  EXPECT_EQ(Value(s, "grpc_server_handled_total", Call("GetCell", "NOT_FOUND")), 1.0);
  EXPECT_EQ(Value(s, "grpc_server_handling_seconds_count", Call("GetCell")), 4.0);
  EXPECT_EQ(Value(s, "grpc_server_started_total", Call("AddPoints")), 2.0);
  EXPECT_EQ(Value(s, "grpc_server_handled_total", Call("AddPoints", "OK")), 2.0);
  EXPECT_EQ(Value(s, "grpc_server_handled_total", Call("CreateCell", "OK")), 2.0);
  // The histogram's +Inf bucket holds every call.
  auto inf = Call("GetCell");
  inf["le"] = "+Inf";
  EXPECT_EQ(Value(s, "grpc_server_handling_seconds_bucket", inf), 4.0);
  // Two stored batches of 8 and 5 points; one commit per write call.
  EXPECT_EQ(Value(s, "handclasp_store_commit_points_count"), 2.0);
  EXPECT_EQ(Value(s, "handclasp_store_commit_points_sum"), 13.0);
  EXPECT_EQ(Value(s, "handclasp_store_commit_seconds_count", {{"operation", "AddPoints"}}), 2.0);
  EXPECT_EQ(Value(s, "handclasp_store_commit_seconds_count", {{"operation", "CreateCell"}}), 2.0);
  EXPECT_EQ(Value(s, "handclasp_cells"), 2.0);
  EXPECT_EQ(Value(s, "handclasp_active_calibration_version", {{"cell", "c1"}}), 0.0);
  EXPECT_FALSE(Value(s, "handclasp_active_calibration_age_seconds", {{"cell", "c1"}}));
  EXPECT_GT(*Value(s, "handclasp_database_bytes", {{"file", "db"}}), 0.0);
  EXPECT_EQ(Value(s, "handclasp_solve_queue_depth"), 0.0);
  // Five writes (2 CreateCell, CreateSession, 2 AddPoints) one after the
  // other: five transactions of one write each (group commit groups only
  // concurrent writes).
  EXPECT_EQ(Value(s, "handclasp_store_writes_total"), 5.0);
  EXPECT_EQ(Value(s, "handclasp_store_write_transactions_total"), 5.0);
  EXPECT_EQ(Value(s, "handclasp_store_largest_write_group"), 1.0);

  // A replayed batch is a call but not a stored batch.
  auto again = testing::PlantPoints(session->name(), 5, 2, "same-request");
  ASSERT_TRUE(client_->AddPoints(again).ok());
  ASSERT_TRUE(client_->AddPoints(again).ok());
  s = Scrape();
  EXPECT_EQ(Value(s, "grpc_server_handled_total", Call("AddPoints", "OK")), 4.0);
  EXPECT_EQ(Value(s, "handclasp_store_commit_points_count"), 3.0);

  // A solve (floor:wall: the known-tilt family), then its activation.
  v1::SolveSessionRequest solve;
  solve.set_name(session->name());
  solve.mutable_options()->set_estimator(v1::OPTIMAL);
  auto calibration = client_->SolveSession(solve);
  ASSERT_TRUE(calibration.ok()) << calibration.status().message();
  ASSERT_TRUE(client_->ActivateCalibration(calibration->name(), "commissioning").ok());
  s = Scrape();
  EXPECT_EQ(Value(s, "handclasp_solve_seconds_count",
                  {{"estimator", "optimal"}, {"family", "known_tilt"}}),
            1.0);
  EXPECT_EQ(Value(s, "handclasp_active_calibration_version", {{"cell", "c1"}}), 1.0);
  EXPECT_EQ(Value(s, "handclasp_active_calibration_version", {{"cell", "c2"}}), 0.0);
  const auto age_s = Value(s, "handclasp_active_calibration_age_seconds", {{"cell", "c1"}});
  ASSERT_TRUE(age_s);
  EXPECT_GE(*age_s, 0.0);
  EXPECT_LT(*age_s, 60.0);
}

TEST_F(MetricsE2eTest, CountsOpenWatchStreams) {
  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("floor");
  ASSERT_TRUE(client_->CreateCell("c1", cell).ok());
  v1::WatchCalibrationsRequest request;
  request.set_parent("cells/c1");
  auto watch = client_->WatchCalibrations(request);
  auto watching = [&](double expected) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (std::chrono::steady_clock::now() < deadline) {
      if (Value(Scrape(), "handclasp_watch_streams") == expected) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  };
  EXPECT_TRUE(watching(1.0));
  watch->Cancel();
  v1::ActivationEvent event;
  while (watch->Next(&event)) {
  }
  EXPECT_TRUE(watching(0.0));
  auto labels = Call("WatchCalibrations");
  labels["grpc_type"] = "server_stream";
  EXPECT_EQ(Value(Scrape(), "grpc_server_started_total", labels), 1.0);
}

TEST_F(MetricsE2eTest, JsonLogHasOneObjectPerLineWithTheCallFields) {
  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  ASSERT_TRUE(client_->CreateCell("c1", cell).ok());
  EXPECT_EQ(client_->GetCell("cells/nope").status().code(), StatusCode::kNotFound);
  client_.reset();
  ASSERT_EQ(server_->Terminate(), 0);

  std::istringstream lines(server_->stderr_text());
  std::string line;
  int parsed = 0, calls = 0;
  bool saw_not_found = false;
  while (std::getline(lines, line)) {
    if (line.empty()) continue;
    nlohmann::json j;
    ASSERT_NO_THROW(j = nlohmann::json::parse(line)) << line;
    ASSERT_TRUE(j.is_object()) << line;
    ++parsed;
    ASSERT_TRUE(j.contains("time") && j["time"].is_string()) << line;
    ASSERT_TRUE(j.contains("level") && j["level"].is_string()) << line;
    if (!j.contains("method")) {
      EXPECT_TRUE(j.contains("msg")) << line;
      continue;
    }
    ++calls;
    for (const char* key : {"cell", "code", "actor", "peer"}) {
      EXPECT_TRUE(j.contains(key) && j[key].is_string()) << key << " in " << line;
    }
    EXPECT_TRUE(j["duration_ms"].is_number()) << line;
    EXPECT_EQ(j["actor"], kActor) << line;
    EXPECT_EQ(j["peer"].get<std::string>().rfind("ipv4:127.0.0.1:", 0), 0u) << line;
    if (j["method"] == "GetCell") {
      saw_not_found = true;
      EXPECT_EQ(j["code"], "NOT_FOUND");
      EXPECT_EQ(j["cell"], "nope");
      EXPECT_EQ(j["level"], "info");
      EXPECT_TRUE(j["msg"].is_string());
    }
  }
  EXPECT_EQ(calls, 2);
  EXPECT_TRUE(saw_not_found);
  EXPECT_GT(parsed, calls);  // the start-up and shutdown lines are JSON too
}

TEST_F(MetricsE2eTest, AMetricsPortInUseStopsTheStartNamingTheFlag) {
  ServerProcess second(dir_, dir_ + "/second.db");
  second.set_extra_args({"--metrics-listen", "127.0.0.1:" + std::to_string(metrics_port_)});
  std::string error;
  EXPECT_FALSE(second.Start(&error));
  EXPECT_NE(error.find("--metrics-listen 127.0.0.1:" + std::to_string(metrics_port_)),
            std::string::npos)
      << error;
  EXPECT_NE(error.find("status 1"), std::string::npos) << error;
}

}  // namespace
}  // namespace handclasp
