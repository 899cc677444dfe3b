// service_bench: latency of the handclasp service's calls, p50/p99 over N
// calls each, against an empty gRPC call (the standard health Check):
//
//   empty      grpc.health.v1.Health/Check
//   AddPoints  1 point, a new request id each call (one durable commit)
//   Solve      SolveSession on 12 floor:wall points, optimal, stored
//   sqlite     a bare SQLite commit (C API, WAL, synchronous=FULL, one-row
//              INSERT) in a temp file on the same disk as the database
//
// Usage: service_bench [--server HOST:PORT] [--n N] [--db-dir DIR]
// Without --server it starts build's handclaspd on 127.0.0.1:0 with a fresh
// database in a temp folder (or --db-dir) and stops it at the end. Built by
// tests/e2e/cli.cmake (target service_bench); a program, not a ctest test.
#include <grpcpp/grpcpp.h>
#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "client/lib/client.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/e2e/server_process.h"

namespace {

namespace v1 = ::handclasp::v1;
using Clock = std::chrono::steady_clock;

struct Stats {
  std::string name;
  double p50_us = 0;
  double p99_us = 0;
  double mean_us = 0;
  int failures = 0;
};

// Runs `call` n times (after 10 warm-up calls); latencies in microseconds.
Stats Measure(const std::string& name, int n, const std::function<bool()>& call) {
  for (int i = 0; i < 10; ++i) call();
  std::vector<double> us;
  Stats stats;
  stats.name = name;
  for (int i = 0; i < n; ++i) {
    const auto start = Clock::now();
    const bool ok = call();
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - start).count());
    if (!ok) ++stats.failures;
  }
  std::sort(us.begin(), us.end());
  auto quantile = [&](double q) {
    const size_t index = static_cast<size_t>(std::ceil(q * static_cast<double>(us.size()))) - 1;
    return us[std::min(index, us.size() - 1)];
  };
  stats.p50_us = quantile(0.50);
  stats.p99_us = quantile(0.99);
  double sum = 0;
  for (double v : us) sum += v;
  stats.mean_us = sum / static_cast<double>(us.size());
  return stats;
}

// The example's floor:wall geometry: b1_R_b2 = Rz(180) Ry(90) Rz(-180) ~ a
// rotation about y by 90 deg, t = (1303.3, -102.3, 1386.3) mm, 12 points
// with small deterministic perturbations.
void FillPoints(v1::AddPointsRequest* request) {
  for (int i = 0; i < 12; ++i) {
    const double x = 300.0 + 80.0 * i;
    const double y = -400.0 + 70.0 * ((i * 5) % 12);
    const double z = 500.0 + 60.0 * ((i * 7) % 12);
    // p1 = R p2 + t with R = Ry(90): R (a, b, c) = (c, b, -a).
    const double a = -(z - 1386.3);
    const double b = y + 102.3;
    const double c = x - 1303.3;
    const double e = 0.3 * std::sin(1.7 * i);
    v1::Point* p = request->add_points();
    p->mutable_b1_p_mm()->set_x(x + e);
    p->mutable_b1_p_mm()->set_y(y - e);
    p->mutable_b1_p_mm()->set_z(z + 0.5 * e);
    p->mutable_b2_p_mm()->set_x(a);
    p->mutable_b2_p_mm()->set_y(b);
    p->mutable_b2_p_mm()->set_z(c);
  }
}

bool Exec(sqlite3* db, const char* sql) {
  char* error = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &error) != SQLITE_OK) {
    std::fprintf(stderr, "sqlite: %s: %s\n", sql, error != nullptr ? error : "?");
    sqlite3_free(error);
    return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  std::string server;
  std::string db_dir;
  int n = 200;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--server" && i + 1 < argc) {
      server = argv[++i];
    } else if (arg == "--n" && i + 1 < argc) {
      n = std::max(1, std::atoi(argv[++i]));
    } else if (arg == "--db-dir" && i + 1 < argc) {
      db_dir = argv[++i];
    } else {
      std::fprintf(stderr, "usage: service_bench [--server HOST:PORT] [--n N] [--db-dir DIR]\n");
      return 2;
    }
  }

  const bool own_dir = db_dir.empty();
  if (own_dir) db_dir = handclasp::testing::MakeTempDir();
  std::unique_ptr<handclasp::testing::ServerProcess> process;
  if (server.empty()) {
    process = std::make_unique<handclasp::testing::ServerProcess>(db_dir, db_dir + "/bench.db");
    std::string error;
    if (!process->Start(&error) || !process->WaitServing()) {
      std::fprintf(stderr, "cannot start handclaspd: %s\n", error.c_str());
      return 1;
    }
    server = process->target();
  }

  handclasp::client::ConnectionOptions options;
  options.target = server;
  options.actor = "service_bench";
  handclasp::client::Client client(options);
  auto channel = grpc::CreateChannel(server, grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);

  // A cell and a session for the benchmark.
  const std::string cell_id =
      "bench-" +
      std::to_string(std::chrono::system_clock::now().time_since_epoch().count() % 1000000000);
  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  auto created = client.CreateCell(cell_id, cell);
  if (!created.ok()) {
    std::fprintf(stderr, "CreateCell: %s\n", created.status().message().c_str());
    return 1;
  }
  auto session = client.CreateSession(created->name(), v1::Session());
  auto solve_session = client.CreateSession(created->name(), v1::Session());
  if (!session.ok() || !solve_session.ok()) {
    std::fprintf(stderr, "CreateSession failed\n");
    return 1;
  }
  v1::AddPointsRequest twelve;
  twelve.set_parent(solve_session->name());
  FillPoints(&twelve);
  if (!client.AddPoints(twelve).ok()) {
    std::fprintf(stderr, "AddPoints (12) failed\n");
    return 1;
  }

  std::vector<Stats> results;
  results.push_back(Measure("empty call (health Check)", n, [&] {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    return health->Check(&context, request, &response).ok();
  }));
  int counter = 0;
  results.push_back(Measure("AddPoints (1 point, new request id)", n, [&] {
    v1::AddPointsRequest request;
    request.set_parent(session->name());
    request.set_request_id(handclasp::client::Client::NewRequestId());
    v1::Point* p = request.add_points();
    const double v = 100.0 + (counter++ % 1000);
    p->mutable_b1_p_mm()->set_x(v);
    p->mutable_b1_p_mm()->set_y(-v);
    p->mutable_b1_p_mm()->set_z(500);
    p->mutable_b2_p_mm()->set_x(v);
    p->mutable_b2_p_mm()->set_y(v);
    p->mutable_b2_p_mm()->set_z(700);
    return client.AddPoints(request).ok();
  }));
  results.push_back(Measure("SolveSession (12 pts, floor:wall, optimal)", n, [&] {
    v1::SolveSessionRequest request;
    request.set_name(solve_session->name());
    request.mutable_options()->set_estimator(v1::OPTIMAL);
    request.set_validate_only(false);
    return client.SolveSession(request).ok();
  }));

  // A bare SQLite commit next to the database.
  const std::string sqlite_path = db_dir + "/bare-commit.db";
  sqlite3* db = nullptr;
  if (sqlite3_open(sqlite_path.c_str(), &db) != SQLITE_OK || !Exec(db, "PRAGMA journal_mode=WAL") ||
      !Exec(db, "PRAGMA synchronous=FULL") ||
      !Exec(db, "CREATE TABLE IF NOT EXISTS t (id INTEGER PRIMARY KEY, v REAL)")) {
    std::fprintf(stderr, "sqlite setup failed\n");
    return 1;
  }
  sqlite3_stmt* insert = nullptr;
  sqlite3_prepare_v2(db, "INSERT INTO t (v) VALUES (?)", -1, &insert, nullptr);
  results.push_back(Measure("bare SQLite commit (WAL, sync=FULL)", n, [&] {
    if (!Exec(db, "BEGIN IMMEDIATE")) return false;
    sqlite3_bind_double(insert, 1, 1.5);
    const bool ok = sqlite3_step(insert) == SQLITE_DONE;
    sqlite3_reset(insert);
    return Exec(db, "COMMIT") && ok;
  }));
  sqlite3_finalize(insert);
  sqlite3_close(db);

  const Stats& empty = results[0];
  std::printf("service_bench: %s, N = %d per row (after 10 warm-up calls), latencies in us\n\n",
              server.c_str(), n);
  std::printf("%-44s %10s %10s %10s %12s %12s %6s\n", "call", "p50 (us)", "p99 (us)", "mean (us)",
              "p50 / empty", "p99 / empty", "fail");
  for (const Stats& s : results) {
    std::printf("%-44s %10.1f %10.1f %10.1f %12.2f %12.2f %6d\n", s.name.c_str(), s.p50_us,
                s.p99_us, s.mean_us, s.p50_us / empty.p50_us, s.p99_us / empty.p99_us, s.failures);
  }

  int status = 0;
  for (const Stats& s : results) status |= s.failures > 0 ? 1 : 0;
  if (process) {
    const int code = process->Terminate();
    if (code != 0) {
      std::fprintf(stderr, "handclaspd exited with %d\n", code);
      status = 1;
    }
  }
  if (own_dir) handclasp::testing::RemoveDir(db_dir);
  return status;
}
