// write_scaling_bench: how durable writes scale with concurrent clients.
//
// Starts handclaspd (fresh SQLite file in a temp folder) and runs, closed loop,
// each for --seconds:
//   AddPoints x N   N = 1, 4, 16, 32, 64 clients, each on its own connection
//                   and its own cell: one-point batches with request ids, every
//                   one a durable commit (synchronous=FULL)
//   AddPoints 32 on one cell
//   GetCell x1, x32 the RPC ceiling of this machine (reads, no commit)
//   fsync           the bare fdatasync rate of a 4 KiB write in the same folder
//   baseline        AddPoints x1 and x32 against a second handclaspd started
//                   with --max-group-writes 1 (a commit and an fsync per
//                   write: the store before group commit), in the same run
//   PostgreSQL      with a test cluster (HANDCLASP_TEST_PG_URI, deploy/pg-cluster.sh;
//                   deploy/test.sh starts one): AddPoints x1 ... x64 and x32 on
//                   one cell against handclaspd on a fresh PostgreSQL database,
//                   and x32, x64 with the clients spread over two handclaspd
//                   on one database
//   watch           activations through one instance, each timed until a
//                   watch stream on the other instance delivers it (two
//                   handclaspd on PostgreSQL: LISTEN/NOTIFY), and on SQLite
//                   through the same instance
// and prints calls/s, p50 and p99 per row, and the ratios the README quotes.
// At the end every acknowledged point is counted back (GetSession's
// point_count): exit 1 when any is missing or an error occurred.
//
// Usage: write_scaling_bench [--seconds 3] [--check]
// --check (ctest bench.write_scaling_check): 1.5 s per row, then the group
// commit's gain at 32 writers over the baseline server's, against a floor
// (kCheck* below).
#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "tests/bench/quantile.h"
#include "tests/e2e/server_process.h"

namespace {

namespace v1 = handclasp::v1;
using handclasp::client::Client;
using handclasp::client::ConnectionOptions;
using Clock = std::chrono::steady_clock;

constexpr int kMaxWriters = 64;
// --check: at 32 writers, group commit must give at least this many times
// the throughput of the same server committing each write alone (3.2-3.6x on
// the 2-core development machine, where a commit costs more CPU than fsync).
constexpr double kCheckGroupGainFloor = 1.3;
// --check on PostgreSQL: 32 writers over 1 writer (PostgreSQL shares one WAL
// flush among concurrent commits; 1.8-2.0x measured on the 2-core machine,
// where handclaspd, the backends and the clients share the CPU; a store that
// serialised its writes would show 1.0x), 32 writers against SQLite's 32,
// and the p99 of an activation made through one instance until a watch on
// the other delivers it. The share of SQLite is a floor against regressions,
// not the target (40%): since SQLite's write path got about 1.9x
// cheaper (no thread per call, no lock-order graph, no count of the
// session's points) PostgreSQL reaches 33-35% of it on these 2 cores, and a
// PostgreSQL engine that lost its one-round-trip AddPoints (8 round trips,
// about 1,100/s) would fall to about 15%.
constexpr double kCheckPostgresScaleFloor = 1.5;
constexpr double kCheckPostgresOfSqliteFloor = 0.22;
constexpr double kCheckWatchP99CeilingMs = 250.0;
constexpr int kWatchActivations = 40;

struct Row {
  std::string name;
  double calls_per_s = 0;
  double p50_ms = 0;
  double p99_ms = 0;
  int64_t errors = 0;
};

std::unique_ptr<Client> Connect(const std::string& target) {
  // One connection per client, as separate cell PCs have.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  auto channel = grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
  ConnectionOptions options;
  options.target = target;
  options.actor = "write_scaling_bench";
  options.timeout = std::chrono::seconds(30);
  options.retry.max_attempts = 1;  // every failure shows as an error
  return std::make_unique<Client>(
      std::shared_ptr<v1::HandclaspService::StubInterface>(v1::HandclaspService::NewStub(channel)),
      options);
}

// Runs `clients` closed loops of `call(client, index, sequence)` for `seconds`.
template <typename Call>
Row RunRow(const std::string& name, int clients, double seconds,
           std::vector<std::unique_ptr<Client>>& connections, Call call) {
  std::vector<std::vector<double>> latency_ms(static_cast<size_t>(clients));
  std::atomic<int64_t> errors{0};
  std::atomic<bool> go{false};
  std::vector<std::thread> threads;
  threads.reserve(static_cast<size_t>(clients));
  const auto duration = std::chrono::duration<double>(seconds);
  for (int i = 0; i < clients; ++i) {
    threads.emplace_back([&, i] {
      while (!go.load()) std::this_thread::yield();
      const auto end = Clock::now() + duration;
      for (int64_t seq = 0; Clock::now() < end; ++seq) {
        const auto start = Clock::now();
        const bool ok = call(*connections[static_cast<size_t>(i)], i, seq);
        latency_ms[static_cast<size_t>(i)].push_back(
            std::chrono::duration<double, std::milli>(Clock::now() - start).count());
        if (!ok) ++errors;
      }
    });
  }
  const auto start = Clock::now();
  go = true;
  for (auto& t : threads) t.join();
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
  std::vector<double> all;
  for (const auto& v : latency_ms) all.insert(all.end(), v.begin(), v.end());
  Row row;
  row.name = name;
  row.calls_per_s = static_cast<double>(all.size()) / elapsed_s;
  row.p50_ms = handclasp::testing::Quantile(all, 0.50);
  row.p99_ms = handclasp::testing::Quantile(all, 0.99);
  row.errors = errors.load();
  return row;
}

// The bare durable-write rate of the folder's file system.
Row FsyncRow(const std::string& dir, double seconds) {
  const std::string path = dir + "/fsync-probe";
  const int fd = open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  Row row;
  row.name = "fsync (4 KiB write + fdatasync)";
  if (fd < 0) {
    row.errors = 1;
    return row;
  }
  std::vector<char> block(4096, 'x');
  std::vector<double> ms;
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  const auto start = Clock::now();
  while (Clock::now() < end) {
    const auto t = Clock::now();
    if (pwrite(fd, block.data(), block.size(), 0) != static_cast<ssize_t>(block.size()) ||
        fdatasync(fd) != 0) {
      ++row.errors;
    }
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t).count());
  }
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
  close(fd);
  unlink(path.c_str());
  row.calls_per_s = static_cast<double>(ms.size()) / elapsed_s;
  row.p50_ms = handclasp::testing::Quantile(ms, 0.5);
  row.p99_ms = handclasp::testing::Quantile(ms, 0.99);
  return row;
}

v1::AddPointsRequest OnePoint(const std::string& session, int client, int64_t seq) {
  v1::AddPointsRequest request;
  request.set_parent(session);
  request.set_request_id("w" + std::to_string(client) + "-" + std::to_string(seq) + "-" +
                         std::to_string(Clock::now().time_since_epoch().count()));
  v1::Point* p = request.add_points();
  const double x_mm = static_cast<double>(seq % 1000);
  p->mutable_b1_p_mm()->set_x(x_mm);
  p->mutable_b1_p_mm()->set_y(client);
  p->mutable_b1_p_mm()->set_z(500);
  p->mutable_b2_p_mm()->set_x(-x_mm);
  p->mutable_b2_p_mm()->set_y(client);
  p->mutable_b2_p_mm()->set_z(700);
  return request;
}

// One handclaspd with its clients: cells w0..w{n-1} and "shared", one open
// session each, and the points each client had acknowledged.
struct Fleet {
  std::vector<std::unique_ptr<handclasp::testing::ServerProcess>> servers;
  std::vector<std::unique_ptr<Client>> connections;  // client i on servers[i % n]
  std::vector<std::string> sessions;
  std::string shared_session;
  std::mutex acked_mu;
  std::vector<int64_t> acked;
  int64_t acked_shared = 0;

  // Empty, or what failed.
  // `db`: a SQLite file name in `dir`, or a PostgreSQL URI that `instances`
  // servers share.
  std::string SetUp(const std::string& dir, const std::string& db,
                    const std::vector<std::string>& extra_args, int clients, int instances = 1) {
    const bool uri = db.rfind("postgresql://", 0) == 0;
    for (int k = 0; k < instances; ++k) {
      servers.push_back(
          std::make_unique<handclasp::testing::ServerProcess>(dir, uri ? db : dir + "/" + db));
      servers.back()->set_extra_args(extra_args);
      std::string error;
      if (!servers.back()->Start(&error) || !servers.back()->WaitServing())
        return "cannot start handclaspd on " + db + ": " + error + servers.back()->stderr_text();
    }
    for (int i = 0; i < clients; ++i) {
      connections.push_back(Connect(servers[static_cast<size_t>(i) % servers.size()]->target()));
    }
    acked.assign(static_cast<size_t>(clients), 0);
    for (int i = 0; i < clients; ++i) sessions.push_back(MakeCell("w" + std::to_string(i)));
    shared_session = MakeCell("shared");
    for (const auto& session : sessions) {
      if (session.empty() || shared_session.empty()) return "set-up of the cells failed";
    }
    return "";
  }
  std::string MakeCell(const std::string& id) {
    v1::Cell cell;
    cell.mutable_robot1()->set_mount("floor");
    cell.mutable_robot2()->set_mount("floor");
    if (!connections[0]->CreateCell(id, cell).ok()) return "";
    auto session = connections[0]->CreateSession("cells/" + id, v1::Session());
    return session.ok() ? session->name() : "";
  }
  // AddPoints of one point to client i's own session (or the shared one).
  bool Add(Client& c, int i, int64_t seq, bool shared) {
    const std::string& session = shared ? shared_session : sessions[static_cast<size_t>(i)];
    auto r = c.AddPoints(OnePoint(session, i, seq));
    if (!r.ok()) return false;
    std::lock_guard<std::mutex> lock(acked_mu);
    ++(shared ? acked_shared : acked[static_cast<size_t>(i)]);
    return true;
  }
  // Acknowledged points that the server does not have.
  int64_t Missing() {
    auto count = [&](const std::string& session) -> int64_t {
      auto s = connections[0]->GetSession(session);
      return s.ok() ? s->point_count() : -1;
    };
    int64_t missing = std::max<int64_t>(0, acked_shared - count(shared_session));
    for (size_t i = 0; i < sessions.size(); ++i) {
      missing += std::max<int64_t>(0, acked[i] - count(sessions[i]));
    }
    return missing;
  }
  // SIGTERM to every server: 0 when all exited 0.
  int Terminate() {
    int status = 0;
    for (auto& server : servers) {
      const int exit_status = server->Terminate();
      if (exit_status != 0) status = exit_status;
    }
    return status;
  }
};

// Activations through `writer`, each timed from the call until `reader`'s
// watch stream delivers its event: the row's calls/s is activations/s.
Row WatchRow(const std::string& name, Fleet& fleet, Client& writer, Client& reader,
             int activations) {
  Row row;
  row.name = name;
  auto fail = [&row] {
    row.errors = 1;
    return row;
  };
  v1::AddPointsRequest points;
  const std::string session = fleet.MakeCell("watched");
  if (session.empty()) return fail();
  points.set_parent(session);
  for (int i = 0; i < 8; ++i) {
    v1::Point* p = points.add_points();
    const double a_mm = 100.0 * i;
    p->mutable_b1_p_mm()->set_x(a_mm);
    p->mutable_b1_p_mm()->set_y(i * i * 7.0);
    p->mutable_b1_p_mm()->set_z(300.0 + (i % 3) * 90.0);
    p->mutable_b2_p_mm()->set_x(a_mm + 1000.0);
    p->mutable_b2_p_mm()->set_y(i * i * 7.0 - 200.0);
    p->mutable_b2_p_mm()->set_z(300.0 + (i % 3) * 90.0 + 50.0);
  }
  if (!writer.AddPoints(points).ok()) return fail();
  std::vector<std::string> versions;
  for (int v = 0; v < 2; ++v) {
    v1::SolveSessionRequest solve;
    solve.set_name(session);
    auto solved = writer.SolveSession(solve);
    if (!solved.ok()) return fail();
    versions.push_back(solved->name());
  }
  const std::string cell = session.substr(0, session.find("/sessions/"));
  v1::WatchCalibrationsRequest request;
  request.set_parent(cell);
  auto watch = reader.WatchCalibrations(request);
  watch->WaitSubscribed();
  std::vector<double> ms;
  const auto start = Clock::now();
  for (int a = 0; a < activations; ++a) {
    const auto t = Clock::now();
    if (!writer.ActivateCalibration(versions[static_cast<size_t>(a) % 2], "bench").ok()) {
      ++row.errors;
      continue;
    }
    v1::ActivationEvent event;
    if (!watch->Next(&event)) return fail();
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t).count());
  }
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
  watch->Cancel();
  row.calls_per_s = static_cast<double>(ms.size()) / elapsed_s;
  row.p50_ms = handclasp::testing::Quantile(ms, 0.5);
  row.p99_ms = handclasp::testing::Quantile(ms, 0.99);
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 3;
  bool check = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--check") {
      check = true;
      seconds = 1.5;
    } else if (a == "--seconds" && i + 1 < argc) {
      seconds = std::atof(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: write_scaling_bench [--seconds S (default 3)] [--check]\n");
      return 2;
    }
  }
  if (!(seconds > 0 && seconds <= 600)) {
    std::fprintf(stderr, "--seconds must be in (0, 600]\n");
    return 2;
  }
  const std::string dir = handclasp::testing::MakeTempDir();
  Fleet grouped, alone;
  std::string error = grouped.SetUp(dir, "grouped.db", {}, kMaxWriters);
  if (error.empty()) error = alone.SetUp(dir, "alone.db", {"--max-group-writes", "1"}, 32);
  if (!error.empty()) {
    std::fprintf(stderr, "%s\n", error.c_str());
    handclasp::testing::RemoveDir(dir);
    return 1;
  }
  auto add_own = [](Fleet& f) {
    return [&f](Client& c, int i, int64_t seq) { return f.Add(c, i, seq, false); };
  };
  auto get_cell = [](Client& c, int i, int64_t) {
    return c.GetCell("cells/w" + std::to_string(i)).ok();
  };

  std::vector<Row> rows;
  rows.push_back(FsyncRow(dir, seconds));
  for (int n : {1, 4, 16, 32, 64}) {
    rows.push_back(RunRow("AddPoints x" + std::to_string(n) + " (own cells)", n, seconds,
                          grouped.connections, add_own(grouped)));
  }
  rows.push_back(
      RunRow("AddPoints x32 (one cell)", 32, seconds, grouped.connections,
             [&](Client& c, int i, int64_t seq) { return grouped.Add(c, i, seq, true); }));
  rows.push_back(RunRow("GetCell x1", 1, seconds, grouped.connections, get_cell));
  rows.push_back(RunRow("GetCell x32", 32, seconds, grouped.connections, get_cell));
  for (int n : {1, 32}) {
    rows.push_back(RunRow("AddPoints x" + std::to_string(n) + " (baseline)", n, seconds,
                          alone.connections, add_own(alone)));
  }

  rows.push_back(WatchRow("watch (SQLite, same instance)", grouped, *grouped.connections[0],
                          *grouped.connections[1], kWatchActivations));

  // PostgreSQL: one instance, then two on one database.
  const std::string pg1_db = handclasp::testing::PostgresDatabaseFor("write_scaling_pg1");
  const std::string pg2_db = handclasp::testing::PostgresDatabaseFor("write_scaling_pg2");
  Fleet pg1, pg2;
  const bool postgres = !pg1_db.empty();
  if (postgres) {
    error = pg1.SetUp(dir, pg1_db, {}, kMaxWriters);
    if (error.empty()) error = pg2.SetUp(dir, pg2_db, {}, kMaxWriters, 2);
    if (!error.empty()) {
      std::fprintf(stderr, "%s\n", error.c_str());
      handclasp::testing::RemoveDir(dir);
      return 1;
    }
    for (int n : {1, 4, 16, 32, 64}) {
      rows.push_back(RunRow("PG AddPoints x" + std::to_string(n) + " (own cells)", n, seconds,
                            pg1.connections, add_own(pg1)));
    }
    rows.push_back(RunRow("PG AddPoints x32 (one cell)", 32, seconds, pg1.connections,
                          [&](Client& c, int i, int64_t seq) { return pg1.Add(c, i, seq, true); }));
    for (int n : {32, 64}) {
      rows.push_back(RunRow("PG2 AddPoints x" + std::to_string(n) + " (own cells)", n, seconds,
                            pg2.connections, add_own(pg2)));
    }
    // connections[0] is on the first instance, [1] on the second.
    rows.push_back(WatchRow("watch (PG, across instances)", pg2, *pg2.connections[1],
                            *pg2.connections[0], kWatchActivations));
  }

  const int64_t missing =
      grouped.Missing() + alone.Missing() + (postgres ? pg1.Missing() + pg2.Missing() : 0);
  const int grouped_exit = grouped.Terminate();
  const int alone_exit = alone.Terminate();
  const int pg_exit = postgres ? std::max(pg1.Terminate(), pg2.Terminate()) : 0;
  handclasp::testing::RemoveDir(dir);

  std::printf(
      "write_scaling_bench: %.1f s per row; handclaspd on 127.0.0.1 with a fresh SQLite file "
      "(group commit); baseline: --max-group-writes 1\n\n",
      seconds);
  std::printf("%-34s %10s %9s %9s %7s\n", "row", "calls/s", "p50 ms", "p99 ms", "errors");
  int64_t errors = 0;
  for (const Row& r : rows) {
    std::printf("%-34s %10.0f %9.2f %9.2f %7lld\n", r.name.c_str(), r.calls_per_s, r.p50_ms,
                r.p99_ms, static_cast<long long>(r.errors));
    errors += r.errors;
  }
  auto find = [&](const std::string& name) -> const Row& {
    for (const Row& r : rows) {
      if (r.name == name) return r;
    }
    return rows.front();
  };
  auto ratio = [](double a, double b) { return a / std::max(b, 1e-9); };
  const Row& w1 = find("AddPoints x1 (own cells)");
  const Row& w32 = find("AddPoints x32 (own cells)");
  const Row& r32 = find("GetCell x32");
  const Row& b1 = find("AddPoints x1 (baseline)");
  const Row& b32 = find("AddPoints x32 (baseline)");
  const double gain = ratio(w32.calls_per_s, b32.calls_per_s);
  std::printf(
      "\nratios: 32 writers over 1: %.2fx throughput, p50 %.2fx (baseline: %.2fx, p50 %.2fx)\n",
      ratio(w32.calls_per_s, w1.calls_per_s), ratio(w32.p50_ms, w1.p50_ms),
      ratio(b32.calls_per_s, b1.calls_per_s), ratio(b32.p50_ms, b1.p50_ms));
  std::printf("        group commit over baseline at 32 writers: %.2fx throughput, p50 %.2fx\n",
              gain, ratio(w32.p50_ms, b32.p50_ms));
  std::printf("        32 writers / 32 readers (GetCell): %.0f%%; 1 writer / bare fsync: %.2fx\n",
              100.0 * ratio(w32.calls_per_s, r32.calls_per_s),
              ratio(w1.calls_per_s, rows.front().calls_per_s));
  const Row& sqlite_watch = find("watch (SQLite, same instance)");
  std::printf("        watch, same instance (SQLite): p50 %.1f ms, p99 %.1f ms\n",
              sqlite_watch.p50_ms, sqlite_watch.p99_ms);
  bool pg_pass = true;
  if (postgres) {
    const Row& p1 = find("PG AddPoints x1 (own cells)");
    const Row& p32 = find("PG AddPoints x32 (own cells)");
    const Row& two32 = find("PG2 AddPoints x32 (own cells)");
    const Row& watch = find("watch (PG, across instances)");
    const double pg_scale = ratio(p32.calls_per_s, p1.calls_per_s);
    const double pg_of_sqlite = ratio(p32.calls_per_s, w32.calls_per_s);
    std::printf(
        "        PostgreSQL 32 writers over 1: %.2fx throughput, p50 %.2fx; 32 writers: %.0f%% of "
        "SQLite's; two instances / one: %.2fx\n",
        pg_scale, ratio(p32.p50_ms, p1.p50_ms), 100.0 * pg_of_sqlite,
        ratio(two32.calls_per_s, p32.calls_per_s));
    std::printf("        watch across instances (PostgreSQL NOTIFY): p50 %.1f ms, p99 %.1f ms\n",
                watch.p50_ms, watch.p99_ms);
    if (check) {
      const bool scale_ok = pg_scale >= kCheckPostgresScaleFloor;
      const bool share_ok = pg_of_sqlite >= kCheckPostgresOfSqliteFloor;
      const bool watch_ok = watch.p99_ms <= kCheckWatchP99CeilingMs;
      std::printf("%s PostgreSQL 32 writers over 1: %.2fx >= %.1fx\n", scale_ok ? "PASS" : "FAIL",
                  pg_scale, kCheckPostgresScaleFloor);
      std::printf("%s watch across instances p99 %.1f ms <= %.0f ms\n", watch_ok ? "PASS" : "FAIL",
                  watch.p99_ms, kCheckWatchP99CeilingMs);
      std::printf("%s PostgreSQL 32 writers / SQLite 32 writers: %.0f%% >= %.0f%%\n",
                  share_ok ? "PASS" : "FAIL", 100.0 * pg_of_sqlite,
                  100.0 * kCheckPostgresOfSqliteFloor);
      pg_pass = scale_ok && share_ok && watch_ok;
    }
  } else {
    std::printf(
        "PostgreSQL rows not run: no test cluster (deploy/pg-cluster.sh start DIR; . DIR/env)\n");
    if (check && std::getenv("CI") != nullptr) {
      std::printf("FAIL --check under CI needs the PostgreSQL rows\n");
      pg_pass = false;
    }
  }
  std::printf("acknowledged points missing: %lld; errors: %lld; handclaspd exits %d %d %d\n",
              static_cast<long long>(missing), static_cast<long long>(errors), grouped_exit,
              alone_exit, pg_exit);
  int status = (missing == 0 && errors == 0 && grouped_exit == 0 && alone_exit == 0 &&
                pg_exit == 0 && pg_pass)
                   ? 0
                   : 1;
  if (check) {
    const bool pass = gain >= kCheckGroupGainFloor;
    std::printf("%s group commit over a commit per write, 32 writers: %.2fx >= %.1fx\n",
                pass ? "PASS" : "FAIL", gain, kCheckGroupGainFloor);
    if (!pass) status = 1;
  }
  return status;
}
