// End-to-end tests: the real handclaspd binary on a loopback port with a fresh
// database, driven through the project's client library (and, for health, the
// standard grpc.health.v1 stub).
#include <google/protobuf/util/time_util.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <atomic>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <set>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "core/error_reason.h"
#include "core/estimator.h"
#include "core/model.h"
#include "core/rotation.h"
#include "db/store.h"
#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "handclasp/v1/handclasp.grpc.pb.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::CalibrationWatch;
using client::Client;
using client::ConnectionOptions;
using google::protobuf::util::TimeUtil;
using testing::ServerProcess;

constexpr const char* kCell = "cells/c1";

// Ground truth b1_T_b2 for floor:wall: Rz(phi) * Ry(90) * Rz(psi).
Eigen::Matrix3d TrueRotation() {
  return Rz(DegToRad(30.0)) * Ry(DegToRad(90.0)) * Rz(DegToRad(-50.0));
}
const Eigen::Vector3d kTrueT(1500.0, -200.0, 800.0);

// n handclasp points with 0.05 mm noise; `salt` shifts the layout so that
// different batches have different coordinates.
std::vector<PointPair> MakePoints(int n, int salt = 0) {
  std::mt19937 rng(1234 + salt);
  std::uniform_real_distribution<double> pos(-800.0, 800.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::vector<PointPair> points;
  for (int i = 0; i < n; ++i) {
    PointPair p;
    p.b2_p_mm = Eigen::Vector3d(pos(rng), pos(rng), pos(rng) + 1000.0);
    p.b1_p_mm =
        TrueRotation() * p.b2_p_mm + kTrueT + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    points.push_back(p);
  }
  return points;
}

void SetVector(const Eigen::Vector3d& v, v1::Vector3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

v1::AddPointsRequest AddRequest(const std::string& session, const std::vector<PointPair>& points,
                                const std::string& request_id = {}) {
  v1::AddPointsRequest request;
  request.set_parent(session);
  request.set_request_id(request_id);
  for (const auto& p : points) {
    v1::Point* out = request.add_points();
    SetVector(p.b1_p_mm, out->mutable_b1_p_mm());
    SetVector(p.b2_p_mm, out->mutable_b2_p_mm());
  }
  return request;
}

Eigen::Matrix3d MatrixOf(const v1::Calibration& c) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r(i, j) = c.b1_r_b2().matrix_row_major(3 * i + j);
  }
  return r;
}

Eigen::Vector3d TranslationOf(const v1::Calibration& c) {
  return Eigen::Vector3d(c.b1_t_b2_mm().x(), c.b1_t_b2_mm().y(), c.b1_t_b2_mm().z());
}

class E2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    db_path_ = dir_ + "/var/handclasp.db";
    StartServer();
  }

  void TearDown() override {
    client_.reset();
    server_.reset();  // SIGKILLs a server still running
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  void StartServer() {
    server_ = std::make_unique<ServerProcess>(dir_, db_path_);
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
    ConnectionOptions options;
    options.target = server_->target();
    options.timeout = std::chrono::seconds(10);
    options.actor = "e2e-test";
    client_ = std::make_unique<Client>(options);
  }

  void RestartServer() {
    // Close our connection first: the server's graceful shutdown otherwise
    // waits (up to its grace period) for connected clients to go away.
    client_.reset();
    ASSERT_EQ(server_->Terminate(), 0) << server_->stderr_text();
    StartServer();
  }

  std::string CreateCellAndSession(const std::string& cell_id = "c1") {
    v1::Cell cell;
    cell.set_display_name("test cell");
    cell.mutable_robot1()->set_mount("floor");
    cell.mutable_robot2()->set_mount("wall");
    auto created = client_->CreateCell(cell_id, cell);
    EXPECT_TRUE(created.ok()) << created.status().message();
    auto session = client_->CreateSession("cells/" + cell_id, v1::Session());
    EXPECT_TRUE(session.ok()) << session.status().message();
    return session.ok() ? session->name() : std::string();
  }

  v1::Calibration Solve(const std::string& session) {
    v1::SolveSessionRequest request;
    request.set_name(session);
    auto c = client_->SolveSession(request);
    EXPECT_TRUE(c.ok()) << c.status().message();
    return c.ok() ? *c : v1::Calibration();
  }

  std::string dir_;
  std::string db_path_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Client> client_;
};

TEST_F(E2eTest, StandardHealthServiceSaysServing) {
  auto channel = grpc::CreateChannel(server_->target(), grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  for (const char* service : {"", "handclasp.v1.HandclaspService"}) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(service);
    grpc::health::v1::HealthCheckResponse response;
    ASSERT_TRUE(stub->Check(&context, request, &response).ok()) << service;
    EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  }
}

TEST_F(E2eTest, WholeWorkflow) {
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());

  // The watch stream, opened before anything is activated.
  auto watch = client_->WatchCalibrations(
      [] {
        v1::WatchCalibrationsRequest r;
        r.set_parent(kCell);
        return r;
      }(),
      std::chrono::seconds(60));
  std::vector<v1::ActivationEvent> events;
  std::mutex events_mutex;
  std::thread watcher([&] {
    v1::ActivationEvent e;
    while (watch->Next(&e)) {
      std::lock_guard<std::mutex> lock(events_mutex);
      events.push_back(e);
    }
  });
  // An ASSERT failing below returns early: still end the stream and join,
  // or the joinable thread would abort the process and orphan the server.
  struct JoinGuard {
    CalibrationWatch* watch;
    std::thread* thread;
    ~JoinGuard() {
      if (thread->joinable()) {
        watch->Cancel();
        thread->join();
      }
    }
  } join_guard{watch.get(), &watcher};

  const auto points = MakePoints(12);
  auto added = client_->AddPoints(AddRequest(session, points));
  ASSERT_TRUE(added.ok()) << added.status().message();
  ASSERT_EQ(added->points_size(), 12);
  EXPECT_FALSE(added->replayed());

  v1::ListPointsRequest list_points;
  list_points.set_parent(session);
  auto listed = client_->ListPoints(list_points);
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed->points_size(), 12);

  // validate_only stores nothing.
  v1::SolveSessionRequest dry;
  dry.set_name(session);
  dry.set_validate_only(true);
  auto dry_run = client_->SolveSession(dry);
  ASSERT_TRUE(dry_run.ok()) << dry_run.status().message();
  EXPECT_EQ(dry_run->version(), 0);
  EXPECT_TRUE(dry_run->name().empty());

  // v1, the same answer as the core on the same points. The request leaves
  // the estimator UNSPECIFIED, which is AUTO (the CLI's default): ROBUST on
  // 12 points of a 2-DOF family (at least 4 more than its minimum of 3).
  const v1::Calibration v1c = Solve(session);
  EXPECT_EQ(v1c.name(), "cells/c1/calibrations/1");
  EXPECT_EQ(v1c.state(), v1::CANDIDATE);
  EXPECT_EQ(v1c.model().name(), "floor:wall");
  EXPECT_EQ(v1c.estimator(), v1::ROBUST);
  EXPECT_EQ(v1c.options().estimator(), v1::AUTO);
  EXPECT_EQ(v1c.point_set().points_size(), 12);
  EXPECT_EQ(v1c.point_set().sha256().size(), 64u);
  EXPECT_EQ(v1c.residuals_size(), 12);
  EXPECT_EQ(v1c.points_used(), 12);
  EXPECT_EQ(v1c.free_parameters(), 5);
  auto model = ParseModel("floor:wall");
  ASSERT_TRUE(model.ok());
  auto direct = handclasp::Solve(Problem{points, *model}, EstimatorKind::kAuto);
  ASSERT_TRUE(direct.ok()) << direct.status().message();
  EXPECT_LT((MatrixOf(v1c) - direct->b1_R_b2).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((TranslationOf(v1c) - direct->b1_t_b2_mm).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(v1c.rms_mm(), direct->rms_mm, 1e-9);
  for (int i = 0; i < 12; ++i) {
    EXPECT_NEAR(v1c.residuals(i).norm_mm(), direct->residuals_mm[i], 1e-9);
  }
  EXPECT_LT((TranslationOf(v1c) - kTrueT).norm(), 1.0);
  EXPECT_EQ(MatrixOf(dry_run.value()), MatrixOf(v1c));

  {
    v1::ListCalibrationsRequest r;
    r.set_parent(kCell);
    auto list = client_->ListCalibrations(r);
    ASSERT_TRUE(list.ok());
    EXPECT_EQ(list->calibrations_size(), 1) << "validate_only must not store";
  }

  auto active1 = client_->ActivateCalibration(v1c.name(), "first calibration");
  ASSERT_TRUE(active1.ok()) << active1.status().message();
  EXPECT_EQ(active1->state(), v1::ACTIVE);
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  const auto t_between =
      TimeUtil::MicrosecondsToTimestamp(std::chrono::duration_cast<std::chrono::microseconds>(
                                            std::chrono::system_clock::now().time_since_epoch())
                                            .count());
  std::this_thread::sleep_for(std::chrono::milliseconds(30));

  // v2 after excluding one point.
  auto excluded = client_->ExcludePoint(added->points(11).name(), "bumped");
  ASSERT_TRUE(excluded.ok()) << excluded.status().message();
  EXPECT_TRUE(excluded->excluded());
  const v1::Calibration v2c = Solve(session);
  EXPECT_EQ(v2c.version(), 2);
  EXPECT_EQ(v2c.point_set().points_size(), 11);
  EXPECT_NE(v2c.point_set().sha256(), v1c.point_set().sha256());
  ASSERT_TRUE(client_->ActivateCalibration(v2c.name(), "more careful").ok());

  // History, newest first, with derived states.
  {
    v1::ListCalibrationsRequest r;
    r.set_parent(kCell);
    auto list = client_->ListCalibrations(r);
    ASSERT_TRUE(list.ok());
    ASSERT_EQ(list->calibrations_size(), 2);
    EXPECT_EQ(list->calibrations(0).version(), 2);
    EXPECT_EQ(list->calibrations(0).state(), v1::ACTIVE);
    EXPECT_EQ(list->calibrations(1).version(), 1);
    EXPECT_EQ(list->calibrations(1).state(), v1::SUPERSEDED);
    EXPECT_TRUE(list->next_page_token().empty());

    r.set_page_size(1);
    auto page1 = client_->ListCalibrations(r);
    ASSERT_TRUE(page1.ok());
    ASSERT_EQ(page1->calibrations_size(), 1);
    EXPECT_EQ(page1->calibrations(0).version(), 2);
    ASSERT_FALSE(page1->next_page_token().empty());
    r.set_page_token(page1->next_page_token());
    auto page2 = client_->ListCalibrations(r);
    ASSERT_TRUE(page2.ok()) << page2.status().message();
    ASSERT_EQ(page2->calibrations_size(), 1);
    EXPECT_EQ(page2->calibrations(0).version(), 1);
  }

  // Active now and active at a time between the two activations.
  auto active_now = client_->GetCalibration("cells/c1/calibrations/active");
  ASSERT_TRUE(active_now.ok());
  EXPECT_EQ(active_now->version(), 2);
  v1::GetCalibrationRequest at;
  at.set_name("cells/c1/calibrations/active");
  *at.mutable_active_time() = t_between;
  auto active_then = client_->GetCalibration(at);
  ASSERT_TRUE(active_then.ok()) << active_then.status().message();
  EXPECT_EQ(active_then->version(), 1);
  *at.mutable_active_time() = TimeUtil::SecondsToTimestamp(1000);
  EXPECT_EQ(client_->GetCalibration(at).status().code(), handclasp::StatusCode::kNotFound);

  // Rollback to v1.
  auto rollback = client_->ActivateCalibration(v1c.name(), "rollback");
  ASSERT_TRUE(rollback.ok());
  EXPECT_EQ(rollback->state(), v1::ACTIVE);
  EXPECT_EQ(client_->GetCalibration(v2c.name())->state(), v1::SUPERSEDED);
  EXPECT_EQ(client_->GetCalibration("cells/c1/calibrations/active")->version(), 1);
  EXPECT_EQ(client_->ActivateCalibration(v1c.name(), "again").status().code(),
            handclasp::StatusCode::kAlreadyExists);

  // Compare v1 and v2.
  v1::CompareCalibrationsRequest cmp;
  cmp.set_name_a(v1c.name());
  cmp.set_name_b(v2c.name());
  cmp.set_workspace_radius_mm(1500.0);
  auto diff = client_->CompareCalibrations(cmp);
  ASSERT_TRUE(diff.ok()) << diff.status().message();
  const Eigen::Matrix3d Ra = MatrixOf(v1c), Rb = MatrixOf(v2c);
  const Eigen::Vector3d dt = TranslationOf(v2c) - TranslationOf(v1c);
  EXPECT_NEAR(diff->translation_distance_mm(), dt.norm(), 1e-9);
  EXPECT_NEAR(diff->delta_rotation_deg(), RadToDeg(GeodesicAngle(Ra, Rb)), 1e-9);
  EXPECT_GE(diff->max_displacement_mm(), dt.norm() - 1e-9);
  EXPECT_LE(diff->max_displacement_mm(), (Ra - Rb).norm() * 1500.0 + dt.norm() + 1e-9);
  EXPECT_GT(diff->max_displacement_mm(), 0.0);

  // The watch saw the three activations: 1, 2, then 1 again.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < deadline) {
    {
      std::lock_guard<std::mutex> lock(events_mutex);
      if (events.size() >= 3) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  watch->Cancel();
  watcher.join();
  EXPECT_EQ(watch->Finish().code(), handclasp::StatusCode::kCancelled);
  ASSERT_EQ(events.size(), 3u);
  EXPECT_EQ(events[0].version(), 1);
  EXPECT_EQ(events[0].previous_version(), 0);
  EXPECT_EQ(events[1].version(), 2);
  EXPECT_EQ(events[1].previous_version(), 1);
  EXPECT_EQ(events[2].version(), 1);
  EXPECT_EQ(events[2].previous_version(), 2);
  EXPECT_EQ(events[2].reason(), "rollback");
  EXPECT_EQ(events[2].actor(), "e2e-test");

  // A replaying watch gets the whole log at once.
  v1::WatchCalibrationsRequest replay;
  replay.set_parent(kCell);
  replay.set_after_sequence(0);
  auto replay_watch = client_->WatchCalibrations(replay, std::chrono::seconds(10));
  v1::ActivationEvent e;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(replay_watch->Next(&e));
    EXPECT_EQ(e.sequence(), i + 1);
  }
  replay_watch->Cancel();
}

// The core words its advice for the CLI (--mount general, --sigma-mm);
// what the API returns and stores names the request's fields instead. A
// floor:floor cell whose robot 2 really leans 5 deg fails the installation
// check, whose stored warning then says how to solve in the API's terms.
TEST_F(E2eTest, StoredWarningsNameApiFieldsNotCliFlags) {
  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("floor");
  ASSERT_TRUE(client_->CreateCell("ff", cell).ok());
  auto session = client_->CreateSession("cells/ff", v1::Session());
  ASSERT_TRUE(session.ok()) << session.status().message();
  const Eigen::Matrix3d b1_R_b2 =
      Eigen::AngleAxisd(5 * 3.14159265358979323846 / 180, Eigen::Vector3d::UnitX())
          .toRotationMatrix();
  const Eigen::Vector3d b1_t_b2(1500, 20, -3);
  v1::AddPointsRequest add;
  add.set_parent(session->name());
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d p1(700 + 90 * i, -400 + 110 * ((i * 5) % 8), 300 + 80 * ((i * 3) % 8));
    const Eigen::Vector3d p2 = b1_R_b2.transpose() * (p1 - b1_t_b2);
    v1::Point* point = add.add_points();
    point->mutable_b1_p_mm()->set_x(p1.x());
    point->mutable_b1_p_mm()->set_y(p1.y());
    point->mutable_b1_p_mm()->set_z(p1.z());
    point->mutable_b2_p_mm()->set_x(p2.x() + 0.01 * (i % 3));
    point->mutable_b2_p_mm()->set_y(p2.y() - 0.01 * (i % 2));
    point->mutable_b2_p_mm()->set_z(p2.z());
  }
  ASSERT_TRUE(client_->AddPoints(add).ok());
  v1::SolveSessionRequest solve;
  solve.set_name(session->name());
  solve.mutable_options()->set_estimator(v1::OPTIMAL);
  auto calibration = client_->SolveSession(solve);
  ASSERT_TRUE(calibration.ok()) << calibration.status().message();
  bool named = false;
  for (const std::string& w : calibration->diagnostics().warnings()) {
    EXPECT_EQ(w.find("--"), std::string::npos) << "a CLI flag in a stored warning: " << w;
    named = named || w.find("robot1_mount") != std::string::npos;
  }
  EXPECT_TRUE(named) << calibration->diagnostics().DebugString();
}

TEST_F(E2eTest, ErrorCodesAndNothingWritten) {
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());

  // Duplicate cell.
  EXPECT_EQ(client_->CreateCell("c1", v1::Cell()).status().code(),
            handclasp::StatusCode::kAlreadyExists);
  // Bad cell id, unknown mount.
  EXPECT_EQ(client_->CreateCell("C 1", v1::Cell()).status().code(),
            handclasp::StatusCode::kInvalidArgument);
  v1::Cell bad_mount;
  bad_mount.mutable_robot1()->set_mount("sideways");
  EXPECT_EQ(client_->CreateCell("c2", bad_mount).status().code(),
            handclasp::StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->GetCell("cells/c2").status().code(), handclasp::StatusCode::kNotFound);

  // Unknown cell / bad names.
  EXPECT_EQ(client_->GetCell("cells/nope").status().code(), handclasp::StatusCode::kNotFound);
  EXPECT_EQ(client_->CreateSession("cells/nope", v1::Session()).status().code(),
            handclasp::StatusCode::kNotFound);
  EXPECT_EQ(client_->GetCell("cell/c1").status().code(), handclasp::StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->GetCalibration("cells/c1/calibrations/0").status().code(),
            handclasp::StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->GetCalibration("cells/c1/calibrations/7").status().code(),
            handclasp::StatusCode::kNotFound);
  EXPECT_EQ(client_->GetCalibration("cells/c1/calibrations/active").status().code(),
            handclasp::StatusCode::kNotFound);

  // A NaN point: INVALID_ARGUMENT, and nothing of the batch is stored.
  auto points = MakePoints(3);
  auto request = AddRequest(session, points);
  request.mutable_points(1)->mutable_b2_p_mm()->set_y(std::nan(""));
  auto nan_result = client_->AddPoints(request);
  EXPECT_EQ(nan_result.status().code(), handclasp::StatusCode::kInvalidArgument);
  EXPECT_NE(nan_result.status().message().find("points[1].b2_p_mm"), std::string::npos)
      << nan_result.status().message();
  request.mutable_points(1)->mutable_b2_p_mm()->set_y(1e9);
  EXPECT_EQ(client_->AddPoints(request).status().code(), handclasp::StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->GetSession(session)->point_count(), 0);

  // Solve with 1 point: FAILED_PRECONDITION, no calibration stored.
  ASSERT_TRUE(client_->AddPoints(AddRequest(session, MakePoints(1))).ok());
  v1::SolveSessionRequest solve;
  solve.set_name(session);
  auto solved = client_->SolveSession(solve);
  EXPECT_EQ(solved.status().code(), handclasp::StatusCode::kFailedPrecondition)
      << solved.status().message();
  v1::ListCalibrationsRequest list;
  list.set_parent(kCell);
  EXPECT_EQ(client_->ListCalibrations(list)->calibrations_size(), 0);

  // Activation needs a version and a reason.
  EXPECT_EQ(client_->ActivateCalibration("cells/c1/calibrations/active", "x").status().code(),
            handclasp::StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->ActivateCalibration("cells/c1/calibrations/1", "").status().code(),
            handclasp::StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->ActivateCalibration("cells/c1/calibrations/1", "why").status().code(),
            handclasp::StatusCode::kNotFound);

  // A closed session takes no points.
  ASSERT_TRUE(client_->CloseSession(session).ok());
  EXPECT_EQ(client_->CloseSession(session).status().code(),
            handclasp::StatusCode::kFailedPrecondition);
  EXPECT_EQ(client_->AddPoints(AddRequest(session, MakePoints(2, 7))).status().code(),
            handclasp::StatusCode::kFailedPrecondition);
  EXPECT_EQ(client_->GetSession(session)->point_count(), 1);

  // The server is still healthy after all that.
  EXPECT_TRUE(server_->WaitServing(std::chrono::seconds(2)));
}

// Every error names its reason in a google.rpc.ErrorInfo (AIP-193), so a
// caller decides without reading the message: RESOURCE_EXHAUSTED is
// SESSION_FULL (open a new session) or DISK_FULL (retry later). First the
// wire, decoded with the standard message definitions and a raw stub (not
// the client library); then the reasons through the client library.
TEST_F(E2eTest, ErrorsCarryAMachineReadableReason) {
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());
  {
    auto stub = v1::HandclaspService::NewStub(
        grpc::CreateChannel(server_->target(), grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::GetCellRequest request;
    request.set_name("cells/nope");
    v1::Cell cell;
    const grpc::Status status = stub->GetCell(&context, request, &cell);
    ASSERT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
    google::rpc::Status details;
    ASSERT_TRUE(details.ParseFromString(status.error_details()))
        << "no google.rpc.Status in grpc-status-details-bin";
    EXPECT_EQ(details.code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_EQ(details.message(), status.error_message());
    ASSERT_EQ(details.details_size(), 1);
    google::rpc::ErrorInfo info;
    ASSERT_TRUE(details.details(0).UnpackTo(&info)) << details.details(0).type_url();
    EXPECT_EQ(info.reason(), "NOT_FOUND");
    EXPECT_EQ(info.domain(), "handclasp.v1");
  }
  const auto reason_of = [](const handclasp::Status& status) { return status.reason(); };
  EXPECT_EQ(reason_of(client_->CreateCell("c1", v1::Cell()).status()), reason::kAlreadyExists);
  EXPECT_EQ(reason_of(client_->GetCell("cell/c1").status()), reason::kInvalidField);
  auto nan = AddRequest(session, MakePoints(3), "nan-batch");
  nan.mutable_points(1)->mutable_b2_p_mm()->set_y(std::nan(""));
  EXPECT_EQ(reason_of(client_->AddPoints(nan).status()), reason::kInvalidField);
  ASSERT_TRUE(client_->AddPoints(AddRequest(session, MakePoints(3), "batch-1")).ok());
  EXPECT_EQ(
      reason_of(client_->AddPoints(AddRequest(session, MakePoints(3, 1), "batch-1")).status()),
      reason::kRequestIdReused);

  // The session-size limit: full sessions refuse the next batch as SESSION_FULL.
  const std::string full = client_->CreateSession(kCell, v1::Session())->name();
  const std::vector<PointPair> many = MakePoints(static_cast<int>(db::kMaxPointsPerBatch));
  for (int64_t stored = 0; stored < db::kMaxPointsPerSession; stored += db::kMaxPointsPerBatch) {
    ASSERT_TRUE(client_->AddPoints(AddRequest(full, many)).ok()) << stored;
  }
  const auto over = client_->AddPoints(AddRequest(full, MakePoints(1)));
  EXPECT_EQ(over.status().code(), handclasp::StatusCode::kResourceExhausted);
  EXPECT_EQ(reason_of(over.status()), reason::kSessionFull) << over.status().message();

  ASSERT_TRUE(client_->CloseSession(session).ok());
  const auto closed = client_->AddPoints(AddRequest(session, MakePoints(2, 7)));
  EXPECT_EQ(closed.status().code(), handclasp::StatusCode::kFailedPrecondition);
  EXPECT_EQ(reason_of(closed.status()), reason::kSessionClosed);
  EXPECT_EQ(reason_of(client_->CloseSession(session).status()), reason::kFailedPrecondition);
}

TEST_F(E2eTest, AuditLogHasEveryChangeWithItsActorAndPeerAndNoFailedOne) {
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());
  const std::string request_id = Client::NewRequestId();
  ASSERT_TRUE(client_->AddPoints(AddRequest(session, MakePoints(12), request_id)).ok());
  // A retry of the same batch and refused calls change nothing: no events.
  ASSERT_TRUE(client_->AddPoints(AddRequest(session, MakePoints(12), request_id)).ok());
  EXPECT_EQ(client_->ActivateCalibration("cells/c1/calibrations/9", "why").status().code(),
            handclasp::StatusCode::kNotFound);
  EXPECT_EQ(client_->CreateCell("c1", v1::Cell()).status().code(),
            handclasp::StatusCode::kAlreadyExists);
  const v1::Calibration c = Solve(session);
  ASSERT_TRUE(client_->ActivateCalibration(c.name(), "commissioning").ok());

  v1::ListAuditEventsRequest request;
  request.set_parent(kCell);
  request.set_page_size(2);
  std::vector<v1::AuditEvent> events;
  do {
    auto page = client_->ListAuditEvents(request);
    ASSERT_TRUE(page.ok()) << page.status().message();
    events.insert(events.end(), page->events().begin(), page->events().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());

  std::vector<std::string> actions;
  for (const auto& e : events) {
    actions.push_back(e.action());
    EXPECT_EQ(e.actor(), "e2e-test");
    EXPECT_EQ(e.peer().rfind("ipv4:127.0.0.1:", 0), 0u) << e.peer();
    EXPECT_EQ(e.cell(), kCell);
    EXPECT_GT(e.event_time().seconds(), 1'600'000'000);
  }
  EXPECT_EQ(actions, (std::vector<std::string>{"ActivateCalibration", "CreateCalibration",
                                               "AddPoints", "CreateSession", "CreateCell"}));
  ASSERT_EQ(events.size(), 5u);
  EXPECT_EQ(events[0].resource(), c.name());
  EXPECT_NE(events[0].details_json().find("\"reason\":\"commissioning\""), std::string::npos)
      << events[0].details_json();
  EXPECT_NE(events[2].details_json().find(request_id), std::string::npos);

  // Bad requests: the specific codes.
  request.set_page_token("");
  request.set_parent("cells/nope");
  EXPECT_EQ(client_->ListAuditEvents(request).status().code(), handclasp::StatusCode::kNotFound);
  request.set_parent("cells/c1/../c2");
  EXPECT_EQ(client_->ListAuditEvents(request).status().code(),
            handclasp::StatusCode::kInvalidArgument);
  request.set_parent(kCell);
  request.set_page_size(-1);
  EXPECT_EQ(client_->ListAuditEvents(request).status().code(),
            handclasp::StatusCode::kInvalidArgument);
}

TEST_F(E2eTest, AddPointsRetryLandsOnce) {
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());
  const auto request = AddRequest(session, MakePoints(12), "batch-0001");
  auto first = client_->AddPoints(request);
  ASSERT_TRUE(first.ok()) << first.status().message();
  EXPECT_FALSE(first->replayed());
  auto second = client_->AddPoints(request);
  ASSERT_TRUE(second.ok()) << second.status().message();
  EXPECT_TRUE(second->replayed());
  ASSERT_EQ(second->points_size(), 12);
  for (int i = 0; i < 12; ++i) {
    EXPECT_EQ(first->points(i).name(), second->points(i).name());
  }
  EXPECT_EQ(client_->GetSession(session)->point_count(), 12);
}

TEST_F(E2eTest, RestartKeepsEverythingAndSigtermExitsZero) {
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());
  ASSERT_TRUE(client_->AddPoints(AddRequest(session, MakePoints(12))).ok());
  const v1::Calibration before = Solve(session);
  ASSERT_TRUE(client_->ActivateCalibration(before.name(), "initial").ok());

  RestartServer();  // asserts that SIGTERM exits 0
  ASSERT_FALSE(HasFatalFailure()) << "the restart failed";

  auto cell = client_->GetCell(kCell);
  ASSERT_TRUE(cell.ok()) << cell.status().message();
  EXPECT_EQ(cell->robot2().mount(), "wall");
  EXPECT_EQ(client_->GetSession(session)->point_count(), 12);
  auto after = client_->GetCalibration("cells/c1/calibrations/active");
  ASSERT_TRUE(after.ok()) << after.status().message();
  EXPECT_EQ(after->version(), 1);
  EXPECT_EQ(after->point_set().sha256(), before.point_set().sha256());
  EXPECT_EQ(MatrixOf(after.value()), MatrixOf(before));
  EXPECT_EQ(TranslationOf(after.value()), TranslationOf(before));
  EXPECT_EQ(after->residuals_size(), 12);
}

TEST_F(E2eTest, Kill9WhilePushingLosesNoAcknowledgedPoint) {
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());

  // A cell PC: batches of 5 points with request ids, as fast as it can.
  constexpr int kBatch = 5;
  std::mutex mutex;
  std::map<std::string, std::vector<std::string>> acknowledged;  // id -> names
  std::vector<v1::AddPointsRequest> sent;
  std::atomic<bool> stop{false};
  std::atomic<int> acked_batches{0};
  ConnectionOptions options = client_->options();
  options.timeout = std::chrono::seconds(2);
  options.retry.max_attempts = 1;
  Client pusher(options);
  std::thread cell_pc([&] {
    for (int b = 0; !stop.load() && b < 10000; ++b) {
      const auto request =
          AddRequest(session, MakePoints(kBatch, 100 + b), "req-" + std::to_string(b));
      {
        std::lock_guard<std::mutex> lock(mutex);
        sent.push_back(request);
      }
      auto r = pusher.AddPoints(request);
      if (!r.ok()) break;  // the server died
      std::vector<std::string> names;
      for (const auto& p : r->points()) names.push_back(p.name());
      std::lock_guard<std::mutex> lock(mutex);
      acknowledged[request.request_id()] = names;
      ++acked_batches;
    }
  });
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (acked_batches.load() < 20 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  server_->Kill9();
  stop = true;
  cell_pc.join();
  ASSERT_GE(acked_batches.load(), 20);

  StartServer();
  // Every acknowledged point is there exactly once.
  std::multiset<std::string> stored;
  std::map<std::string, int> per_request;
  v1::ListPointsRequest list;
  list.set_parent(session);
  list.set_page_size(1000);
  while (true) {
    auto page = client_->ListPoints(list);
    ASSERT_TRUE(page.ok()) << page.status().message();
    for (const auto& p : page->points()) {
      stored.insert(p.name());
      ++per_request[p.request_id()];
    }
    if (page->next_page_token().empty()) break;
    list.set_page_token(page->next_page_token());
  }
  for (const auto& [id, names] : acknowledged) {
    EXPECT_EQ(per_request[id], kBatch) << id;
    for (const auto& name : names) EXPECT_EQ(stored.count(name), 1u) << name;
  }
  // The cell PC re-sends every batch it sent (acknowledged or not): each
  // lands exactly once.
  for (const auto& request : sent) {
    auto r = client_->AddPoints(request);
    ASSERT_TRUE(r.ok()) << r.status().message();
    if (acknowledged.count(request.request_id())) {
      EXPECT_TRUE(r->replayed());
    }
  }
  EXPECT_EQ(client_->GetSession(session)->point_count(),
            static_cast<int64_t>(sent.size()) * kBatch);
}

TEST_F(E2eTest, SecondServerOnTheSamePortExitsOne) {
  ServerProcess second(dir_, dir_ + "/other.db");
  std::string error;
  EXPECT_FALSE(second.Start(&error, server_->target(), std::chrono::seconds(10)));
  EXPECT_NE(error.find("status 1"), std::string::npos) << error;
}

TEST_F(E2eTest, ClientRetriesUnavailableOnlyForIdempotentCalls) {
  ASSERT_EQ(server_->Terminate(), 0);
  ConnectionOptions options = client_->options();
  options.timeout = std::chrono::seconds(5);
  Client client(options);
  auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(client.GetCell(kCell).status().code(), handclasp::StatusCode::kUnavailable);
  const auto idempotent_ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0)
          .count();
  t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(client.CreateCell("c9", v1::Cell()).status().code(),
            handclasp::StatusCode::kUnavailable);
  const auto create_ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0)
          .count();
  // Two backoffs (100 ms + 400 ms) for the retried call, none for Create.
  EXPECT_GE(idempotent_ms, 480);
  EXPECT_LT(create_ms, 400);
}

}  // namespace
}  // namespace handclasp
