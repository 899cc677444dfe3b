// A session at the server's limit, 100,000 points (db::kMaxPointsPerSession),
// pushed through the real handclaspd in batches of db::kMaxPointsPerBatch
// and solved through the server (issue 12, "Benchmark and tests"). It checks
// that the whole path works at that size (limits, message sizes, the pool,
// the stored record) and prints how long each step took; it asserts no time
// (speed claims come from the benchmarks). Its duration depends on the core:
// CTest label `solve-scale`, so that it can be run on its own
// (`ctest -L solve-scale --output-on-failure`) and its time compared.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <chrono>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "client/lib/client.h"
#include "core/rotation.h"
#include "db/store.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using testing::ServerProcess;
using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

TEST(SolveScaleE2eTest, HundredThousandPointSessionSolvesThroughTheServer) {
  const std::string dir = testing::MakeTempDir();
  ASSERT_FALSE(dir.empty());
  ServerProcess server(dir, dir + "/var/handclasp.db");
  std::string error;
  ASSERT_TRUE(server.Start(&error)) << error;
  ASSERT_TRUE(server.WaitServing()) << server.stderr_text();
  ConnectionOptions options;
  options.target = server.target();
  options.timeout = std::chrono::minutes(25);  // the solve: see the label above
  options.actor = "solve-scale-e2e";
  Client client(options);

  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  ASSERT_TRUE(client.CreateCell("c1", cell).ok());
  auto session = client.CreateSession("cells/c1", v1::Session());
  ASSERT_TRUE(session.ok()) << session.status().message();

  // floor:wall, points spread over a 1.6 m cube with 0.05 mm noise.
  const Eigen::Matrix3d b1_R_b2 = Rz(DegToRad(30.0)) * Ry(DegToRad(90.0)) * Rz(DegToRad(-50.0));
  const Eigen::Vector3d b1_t_b2_mm(1500.0, -200.0, 800.0);
  std::mt19937 rng(100000);
  std::uniform_real_distribution<double> pos(-800.0, 800.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  constexpr int64_t kPoints = db::kMaxPointsPerSession;
  const auto add_start = Clock::now();
  for (int64_t added = 0; added < kPoints; added += db::kMaxPointsPerBatch) {
    v1::AddPointsRequest request;
    request.set_parent(session->name());
    for (int i = 0; i < db::kMaxPointsPerBatch; ++i) {
      const Eigen::Vector3d b2_p_mm(pos(rng), pos(rng), pos(rng) + 1000.0);
      const Eigen::Vector3d b1_p_mm =
          b1_R_b2 * b2_p_mm + b1_t_b2_mm + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      v1::Point* p = request.add_points();
      p->mutable_b1_p_mm()->set_x(b1_p_mm.x());
      p->mutable_b1_p_mm()->set_y(b1_p_mm.y());
      p->mutable_b1_p_mm()->set_z(b1_p_mm.z());
      p->mutable_b2_p_mm()->set_x(b2_p_mm.x());
      p->mutable_b2_p_mm()->set_y(b2_p_mm.y());
      p->mutable_b2_p_mm()->set_z(b2_p_mm.z());
    }
    auto r = client.AddPoints(request);
    ASSERT_TRUE(r.ok()) << "batch at " << added << ": " << r.status().message();
  }
  const double add_s = SecondsSince(add_start);

  // The API's default estimator.
  v1::SolveSessionRequest request;
  request.set_name(session->name());
  const auto solve_start = Clock::now();
  auto c = client.SolveSession(request);
  const double solve_s = SecondsSince(solve_start);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->version(), 1);
  EXPECT_EQ(c->point_set().points_size(), kPoints);
  EXPECT_EQ(c->residuals_size(), kPoints);
  std::printf("100,000 points: AddPoints (10 batches) %.2f s, SolveSession (%s) %.2f s\n", add_s,
              v1::Estimator_Name(c->estimator()).c_str(), solve_s);
  RecordProperty("add_points_ms", static_cast<int>(add_s * 1000));
  RecordProperty("solve_ms", static_cast<int>(solve_s * 1000));
  EXPECT_EQ(server.Terminate(), 0) << server.stderr_text();
  if (!::testing::Test::HasFailure()) testing::RemoveDir(dir);
}

}  // namespace
}  // namespace handclasp
