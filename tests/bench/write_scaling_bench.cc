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
// the throughput of the same server committing each write alone (1.9-2.0x on
// the 2-core development machine, where a commit costs more CPU than fsync).
constexpr double kCheckGroupGainFloor = 1.3;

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
  std::unique_ptr<handclasp::testing::ServerProcess> server;
  std::vector<std::unique_ptr<Client>> connections;
  std::vector<std::string> sessions;
  std::string shared_session;
  std::mutex acked_mu;
  std::vector<int64_t> acked;
  int64_t acked_shared = 0;

  // Empty, or what failed.
  std::string SetUp(const std::string& dir, const std::string& db,
                    const std::vector<std::string>& extra_args, int clients) {
    server = std::make_unique<handclasp::testing::ServerProcess>(dir, dir + "/" + db);
    server->set_extra_args(extra_args);
    std::string error;
    if (!server->Start(&error) || !server->WaitServing())
      return "cannot start handclaspd: " + error;
    for (int i = 0; i < clients; ++i) connections.push_back(Connect(server->target()));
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
};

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

  const int64_t missing = grouped.Missing() + alone.Missing();
  const int grouped_exit = grouped.server->Terminate();
  const int alone_exit = alone.server->Terminate();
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
  std::printf("acknowledged points missing: %lld; errors: %lld; handclaspd exits %d %d\n",
              static_cast<long long>(missing), static_cast<long long>(errors), grouped_exit,
              alone_exit);
  int status = (missing == 0 && errors == 0 && grouped_exit == 0 && alone_exit == 0) ? 0 : 1;
  if (check) {
    const bool pass = gain >= kCheckGroupGainFloor;
    std::printf("%s group commit over a commit per write, 32 writers: %.2fx >= %.1fx\n",
                pass ? "PASS" : "FAIL", gain, kCheckGroupGainFloor);
    if (!pass) status = 1;
  }
  return status;
}
