// service_bench: latency of the handclasp service's calls, p50/p99 over N
// calls each, against an empty gRPC call (the standard health Check):
//
//   empty      grpc.health.v1.Health/Check
//   AddPoints  1 point, a new request id each call (one durable commit)
//   Solve      SolveSession on 12 floor:wall points, optimal, stored
//   sqlite     a bare SQLite commit (C API, WAL, synchronous=FULL, one-row
//              INSERT) in a temp file on the same disk as the database
//
// Usage: service_bench [--server HOST:PORT] [--n N] [--db-dir DIR] [--check]
// Without --server it starts build's handclaspd on 127.0.0.1:0 with a fresh
// database in a temp folder (or --db-dir) and stops it at the end. Built by
// tests/e2e/cli.cmake (target service_bench).
//
// --check (ctest bench.service_check): N = 100 rounds by default, each round
// one call of every row in turn (interleaved, so that a burst of load on the
// shared machine hits all rows alike), then the README's ratios (section
// "Benchmarks") against generous ceilings: ratios of p50s within this run,
// never absolute times (kCheck* below). Exit 1 when one fails.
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
#include "tests/bench/quantile.h"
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

Stats Summarize(const std::string& name, std::vector<double> us, int failures) {
  Stats stats;
  stats.name = name;
  stats.failures = failures;
  std::sort(us.begin(), us.end());
  stats.p50_us = handclasp::testing::QuantileOfSorted(us, 0.50);
  stats.p99_us = handclasp::testing::QuantileOfSorted(us, 0.99);
  double sum = 0;
  for (double v : us) sum += v;
  stats.mean_us = sum / static_cast<double>(us.size());
  return stats;
}

// Runs `call` n times (after 10 warm-up calls); latencies in microseconds.
Stats Measure(const std::string& name, int n, const std::function<bool()>& call) {
  for (int i = 0; i < 10; ++i) call();
  std::vector<double> us;
  int failures = 0;
  for (int i = 0; i < n; ++i) {
    const auto start = Clock::now();
    const bool ok = call();
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - start).count());
    if (!ok) ++failures;
  }
  return Summarize(name, std::move(us), failures);
}

struct Row {
  std::string name;
  std::function<bool()> call;
};

// --check: 10 warm-up rounds, then n rounds of one call of every row in turn.
std::vector<Stats> MeasureInterleaved(int n, const std::vector<Row>& rows) {
  for (int i = 0; i < 10; ++i) {
    for (const Row& row : rows) row.call();
  }
  std::vector<std::vector<double>> us(rows.size());
  std::vector<int> failures(rows.size(), 0);
  for (int i = 0; i < n; ++i) {
    for (std::size_t r = 0; r < rows.size(); ++r) {
      const auto start = Clock::now();
      const bool ok = rows[r].call();
      us[r].push_back(std::chrono::duration<double, std::micro>(Clock::now() - start).count());
      if (!ok) ++failures[r];
    }
  }
  std::vector<Stats> stats;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    stats.push_back(Summarize(rows[r].name, std::move(us[r]), failures[r]));
  }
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

// --check. The README's figures are ratios of p50s in one run: a write
// (AddPoints, 1 point) costs about one durable commit plus one RPC (the bare
// SQLite commit plus the empty call), and a stored solve (12 points, optimal)
// 2-3 writes. Ceilings, generous because the machine is shared: in 25 runs
// of --check on the 2-core development machine, with other builds and a
// Monte-Carlo run beside it (load average 3-9), the first ratio was 0.36-2.03
// (a bare commit's fsync on a busy disk varies most) and the second
// 1.10-3.36; the ceilings are about 2.5x above the highest. Upper bounds on
// cost only, so that a faster write path (group commit) never fails them. A
// write path that costs several commits, waits or rescans fails the first
// (a 30 ms sleep in AddPoints gave 8.5 > 5), a much slower solve the second
// (a 30 ms sleep in SolveSession gave 21.6 > 8).
constexpr int kCheckRounds = 100;
constexpr double kCheckWriteOverCommitCeiling = 5.0;
constexpr double kCheckSolveOverWriteCeiling = 8.0;

int CheckRatios(const std::vector<Stats>& results) {
  const Stats& empty = results[0];
  const Stats& add = results[1];
  const Stats& solve = results[2];
  const Stats& commit = results[3];
  int failed = 0;
  auto at_most = [&failed](const std::string& figure, double value, double ceiling,
                           const char* readme) {
    const bool pass = value <= ceiling;
    std::printf("%s %s: %.2f %s %.2f (README: %s)\n", pass ? "PASS" : "FAIL", figure.c_str(), value,
                pass ? "<=" : ">", ceiling, readme);
    if (!pass) ++failed;
  };
  std::printf("\n");
  at_most("AddPoints p50 / (bare SQLite commit p50 + empty call p50)",
          add.p50_us / (commit.p50_us + empty.p50_us), kCheckWriteOverCommitCeiling,
          "a write is about one bare commit + one empty call, 0.4-2x");
  at_most("SolveSession p50 / AddPoints p50", solve.p50_us / add.p50_us,
          kCheckSolveOverWriteCeiling, "a stored solve is 2-3 writes");
  std::printf("%d ratios checked, %d failed\n", 2, failed);
  return failed > 0 ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string server;
  std::string db_dir;
  int n = 0;
  bool check = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--server" && i + 1 < argc) {
      server = argv[++i];
    } else if (arg == "--n" && i + 1 < argc) {
      n = std::max(1, std::atoi(argv[++i]));
    } else if (arg == "--db-dir" && i + 1 < argc) {
      db_dir = argv[++i];
    } else if (arg == "--check") {
      check = true;
    } else {
      std::fprintf(stderr,
                   "usage: service_bench [--server HOST:PORT] [--n N] [--db-dir DIR] [--check]\n");
      return 2;
    }
  }
  if (n == 0) n = check ? kCheckRounds : 200;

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
  auto client = std::make_unique<handclasp::client::Client>(options);
  auto channel = grpc::CreateChannel(server, grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);

  // A cell and a session for the benchmark.
  const std::string cell_id =
      "bench-" +
      std::to_string(std::chrono::system_clock::now().time_since_epoch().count() % 1000000000);
  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  auto created = client->CreateCell(cell_id, cell);
  if (!created.ok()) {
    std::fprintf(stderr, "CreateCell: %s\n", created.status().message().c_str());
    return 1;
  }
  auto session = client->CreateSession(created->name(), v1::Session());
  auto solve_session = client->CreateSession(created->name(), v1::Session());
  if (!session.ok() || !solve_session.ok()) {
    std::fprintf(stderr, "CreateSession failed\n");
    return 1;
  }
  v1::AddPointsRequest twelve;
  twelve.set_parent(solve_session->name());
  FillPoints(&twelve);
  if (!client->AddPoints(twelve).ok()) {
    std::fprintf(stderr, "AddPoints (12) failed\n");
    return 1;
  }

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

  int counter = 0;
  const std::vector<Row> rows = {
      {"empty call (health Check)",
       [&] {
         grpc::ClientContext context;
         context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
         grpc::health::v1::HealthCheckRequest request;
         grpc::health::v1::HealthCheckResponse response;
         return health->Check(&context, request, &response).ok();
       }},
      {"AddPoints (1 point, new request id)",
       [&] {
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
         return client->AddPoints(request).ok();
       }},
      {"SolveSession (12 pts, floor:wall, optimal)",
       [&] {
         v1::SolveSessionRequest request;
         request.set_name(solve_session->name());
         request.mutable_options()->set_estimator(v1::OPTIMAL);
         request.set_validate_only(false);
         return client->SolveSession(request).ok();
       }},
      {"bare SQLite commit (WAL, sync=FULL)",
       [&] {
         if (!Exec(db, "BEGIN IMMEDIATE")) return false;
         sqlite3_bind_double(insert, 1, 1.5);
         const bool ok = sqlite3_step(insert) == SQLITE_DONE;
         sqlite3_reset(insert);
         return Exec(db, "COMMIT") && ok;
       }},
  };
  std::vector<Stats> results;
  if (check) {
    results = MeasureInterleaved(n, rows);
  } else {
    for (const Row& row : rows) results.push_back(Measure(row.name, n, row.call));
  }
  sqlite3_finalize(insert);
  sqlite3_close(db);

  const Stats& empty = results[0];
  if (check) {
    std::printf(
        "service_bench --check: %s, N = %d interleaved rounds (after 10 warm-up rounds), "
        "latencies in us\n\n",
        server.c_str(), n);
  } else {
    std::printf("service_bench: %s, N = %d per row (after 10 warm-up calls), latencies in us\n\n",
                server.c_str(), n);
  }
  std::printf("%-44s %10s %10s %10s %12s %12s %6s\n", "call", "p50 (us)", "p99 (us)", "mean (us)",
              "p50 / empty", "p99 / empty", "fail");
  for (const Stats& s : results) {
    std::printf("%-44s %10.1f %10.1f %10.1f %12.2f %12.2f %6d\n", s.name.c_str(), s.p50_us,
                s.p99_us, s.mean_us, s.p50_us / empty.p50_us, s.p99_us / empty.p99_us, s.failures);
  }

  int status = 0;
  for (const Stats& s : results) status |= s.failures > 0 ? 1 : 0;
  if (check) status |= CheckRatios(results);
  // handclaspd's graceful shutdown waits for connected clients to go away.
  health.reset();
  channel.reset();
  client.reset();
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
