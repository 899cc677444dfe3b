// load_bench: handclaspd under the load of many concurrent clients, each on
// its own connection, as a line of cell PCs and a few engineers would put on
// it, for a fixed time:
//
//   cell PCs   (3 of every 4 clients, one cell each): AddPoints batches of
//              1-10 points with request ids (now and then a retry of the
//              previous batch, which must come back replayed), SolveSession
//              every 3-5 batches once the session has >= 6 points, now and
//              then a look at the cell's history, and a new session after
//              20-60 points (CloseSession + CreateSession)
//   engineers  (the 4th client): ListCalibrations (BASIC, sometimes FULL),
//              GetCalibration of the active and of a listed version, and on
//              the cells each engineer looks after, every 10th round,
//              CompareCalibrations + ActivateCalibration of the newest
//              CANDIDATE
//   baseline   every client calls the standard health Check (an empty call)
//              every 4th round, so that latencies read as ratios to an empty
//              call made under the same load
//
// Points come from a known true b1_T_b2 per cell (in its mounts' rotation
// family) plus 0.1 mm noise, so every solve succeeds. The clients are
// closed-loop (no think time): the table shows the server saturated, and the
// benchmark's own clients share the machine with it.
//
// Prints, per method: calls, errors, p50 / p99 / max latency in ms, p50 and
// p99 over the health Check's, calls per second; then the server's peak
// memory (VmHWM) and the database size. Every error is printed with its code
// and message. Exit 1 on any error, or when the points stored differ from the
// points acknowledged.
//
// Usage: load_bench [--target HOST:PORT] [--clients 32] [--seconds 180] [--seed 1] [--check]
// Without --target it starts build's handclaspd on 127.0.0.1:0 with a fresh
// database in a temp folder (removed at the end); with HANDCLASP_TEST_ENGINE=postgres
// on a fresh PostgreSQL database of the test cluster (tests/e2e/server_process.h). Built by
// tests/bench/load.cmake (target load_bench).
//
// --check (ctest bench.load_check): --seconds 5 by default, then the README's
// ratio (section "Benchmarks": reads p50 2-3x the Check) against a generous
// ceiling, a ratio of p50s within this run, never an absolute time
// (kCheck* below); exit 1 when it fails, as on any error.
#include <grpcpp/grpcpp.h>
#include <sys/stat.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "client/lib/client.h"
#include "core/rotation.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/bench/quantile.h"
#include "tests/e2e/server_process.h"

namespace {

namespace v1 = ::handclasp::v1;
using handclasp::client::Client;
using handclasp::client::ConnectionOptions;
using Clock = std::chrono::steady_clock;

constexpr double kNoise_mm = 0.1;
constexpr int kSetupPoints = 12;
constexpr int kMaxErrorLines = 50;
// Method names, in the order of the table.
constexpr const char* kCheck = "Check (health, baseline)";
const std::vector<std::string> kMethodOrder = {kCheck,
                                               "AddPoints",
                                               "AddPoints (retry)",
                                               "SolveSession",
                                               "ListCalibrations",
                                               "GetCalibration",
                                               "GetCalibration (active)",
                                               "CompareCalibrations",
                                               "ActivateCalibration",
                                               "CreateSession",
                                               "CloseSession"};

// --check: the README's "reads p50 2-3x the Check" as a ceiling on every
// read method's p50 over the Check's p50 in this run (32 clients, 5 s).
// In 16 runs on the 2-core development machine with other builds and a
// Monte-Carlo run beside it (load average 3-9) the ratios were 1.18-2.45;
// the ceiling is 2x the highest, 1.7x the README's 3x. Reads that queue
// behind the single writer (p50 about 80x the Check, like the writes) or
// scan a growing table fail it (a 20 ms sleep in ListCalibrations and
// GetCalibration gave 26 > 5). Writes are not checked: their ratio (about
// 100x) is a cost that group commit is meant to cut.
constexpr double kCheckSeconds = 5;
constexpr double kCheckReadOverCheckCeiling = 5.0;
const std::vector<std::string> kReadMethods = {"ListCalibrations", "GetCalibration",
                                               "GetCalibration (active)", "CompareCalibrations"};

struct Flags {
  std::string target;
  int clients = 32;
  double seconds = 180;
  uint64_t seed = 1;
  bool check = false;
};

// A cell and the true b1_T_b2 its points are made from.
struct CellSpec {
  std::string name;
  std::string mount1, mount2;
  Eigen::Matrix3d b1_R_b2;
  Eigen::Vector3d b1_t_b2_mm;
};

// One client's results, merged after the run (no locking while it runs).
struct Recorder {
  std::map<std::string, std::vector<double>> latency_ms;
  std::map<std::string, int64_t> errors;
  std::vector<std::string> error_lines;
  int64_t points_stored = 0;  // newly stored (not replayed) points acknowledged

  void Record(const std::string& method, Clock::time_point start, const handclasp::Status& status) {
    latency_ms[method].push_back(
        std::chrono::duration<double, std::milli>(Clock::now() - start).count());
    if (!status.ok()) Fail(method, status.ToString());
  }
  void Fail(const std::string& method, const std::string& what) {
    ++errors[method];
    if (error_lines.size() < kMaxErrorLines) error_lines.push_back(method + ": " + what);
  }
};

// One client: its own channel (and so its own TCP connection), the client
// library over it, and the health stub on the same channel.
struct Connection {
  std::unique_ptr<Client> client;
  std::unique_ptr<grpc::health::v1::Health::Stub> health;
};

// How long a client may take to connect before the run starts.
constexpr auto kConnectTimeout = std::chrono::seconds(20);

// Connects before the run's clock starts and waits until the connection is
// READY (gRPC reconnects with its backoff meanwhile), so that the table
// measures calls on established connections, as cell PCs that stay
// connected make them, and not 32 TCP and HTTP/2 handshakes racing the
// first calls. error: why the connection did not come up in time.
Connection Connect(const std::string& target, const std::string& actor, std::string* error) {
  // Channels with equal arguments share one connection through gRPC's global
  // subchannel pool; 32 cell PCs have 32 connections, so each client gets a
  // pool of its own.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  auto channel = grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
  ConnectionOptions options;
  options.target = target;
  options.actor = actor;
  options.timeout = std::chrono::seconds(60);
  // Every UNAVAILABLE must show as an error, not be hidden by a retry. A
  // solve refused by a full solve pool is waited out as the library does by
  // default (the server's retry hint), so SolveSession's latency includes
  // those waits: the pool is the server's bound, not a failure.
  options.retry.max_attempts = 1;
  Connection c;
  c.client = std::make_unique<Client>(
      std::shared_ptr<v1::HandclaspService::StubInterface>(v1::HandclaspService::NewStub(channel)),
      options);
  c.health = grpc::health::v1::Health::NewStub(channel);
  if (!channel->WaitForConnected(std::chrono::system_clock::now() + kConnectTimeout)) {
    *error = actor + ": not connected to " + target + " within " +
             std::to_string(kConnectTimeout.count()) + " s (channel state " +
             std::to_string(static_cast<int>(channel->GetState(false))) + ")";
  }
  return c;
}

void HealthCheck(Connection& c, Recorder& rec) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  const auto start = Clock::now();
  grpc::Status status = c.health->Check(&context, request, &response);
  if (status.ok() && response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "health says not SERVING");
  }
  rec.Record(kCheck, start, handclasp::client::FromGrpcStatus(status));
}

// The true pose of robot 2's base for a cell with the given mounts: a
// rotation in the family the mounts declare, a translation of a few metres.
CellSpec MakeCellSpec(const std::string& name, int kind, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> angle(-handclasp::kPi, handclasp::kPi);
  std::uniform_real_distribution<double> t_xy(-2000.0, 2000.0);
  std::uniform_real_distribution<double> t_z(-500.0, 1500.0);
  CellSpec c;
  c.name = name;
  switch (kind % 4) {
    case 0:
      c.mount1 = "floor";
      c.mount2 = "wall";
      c.b1_R_b2 =
          handclasp::Rz(angle(rng)) * handclasp::Ry(handclasp::kPi / 2) * handclasp::Rz(angle(rng));
      break;
    case 1:
      c.mount1 = "floor";
      c.mount2 = "floor";
      c.b1_R_b2 = handclasp::Rz(angle(rng));
      break;
    case 2:
      c.mount1 = "floor";
      c.mount2 = "ceiling";
      c.b1_R_b2 = handclasp::Rz(angle(rng)) * handclasp::Rx(handclasp::kPi);
      break;
    default: {
      c.mount1 = "unknown";
      c.mount2 = "unknown";
      const Eigen::Vector3d axis = Eigen::Vector3d(angle(rng), angle(rng), angle(rng)).normalized();
      c.b1_R_b2 = handclasp::MatrixFromRotationVector(axis * angle(rng));
      break;
    }
  }
  c.b1_t_b2_mm = Eigen::Vector3d(t_xy(rng), t_xy(rng), t_z(rng));
  return c;
}

void SetVector(const Eigen::Vector3d& v, v1::Vector3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

// n handclasp points within robot 2's reach, read in both bases.
void AddTruePoints(const CellSpec& cell, int n, std::mt19937_64& rng, v1::AddPointsRequest* req) {
  std::uniform_real_distribution<double> reach(-900.0, 900.0);
  std::uniform_real_distribution<double> height(100.0, 1500.0);
  std::normal_distribution<double> noise(0.0, kNoise_mm);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d b2_p(reach(rng), reach(rng), height(rng));
    const Eigen::Vector3d b1_p =
        cell.b1_R_b2 * b2_p + cell.b1_t_b2_mm + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    v1::Point* p = req->add_points();
    SetVector(b1_p, p->mutable_b1_p_mm());
    SetVector(b2_p, p->mutable_b2_p_mm());
  }
}

int Uniform(std::mt19937_64& rng, int lo, int hi) {
  return std::uniform_int_distribution<int>(lo, hi)(rng);
}
bool Chance(std::mt19937_64& rng, double p) {
  return std::uniform_real_distribution<double>(0.0, 1.0)(rng) < p;
}

struct Run {
  Flags flags;
  std::vector<CellSpec> cells;
  Clock::time_point end;
};

// A cell PC on cell `index`: pushes points, solves, rotates sessions.
void CellPc(const Run& run, int index, Connection& c, Recorder& rec) {
  std::mt19937_64 rng(run.flags.seed * 1000003u + static_cast<uint64_t>(index));
  const CellSpec& cell = run.cells[index];
  auto open_session = [&]() -> std::string {
    const auto start = Clock::now();
    auto s = c.client->CreateSession(cell.name, v1::Session());
    rec.Record("CreateSession", start, s.status());
    return s.ok() ? s->name() : std::string();
  };
  std::string session = open_session();
  int session_points = 0;
  int session_target = Uniform(rng, 20, 60);
  int adds_since_solve = 0;
  int solve_every = Uniform(rng, 3, 5);
  int64_t batch = 0;
  v1::AddPointsRequest last;
  std::vector<std::string> last_names;
  for (int round = 0; Clock::now() < run.end && !session.empty(); ++round) {
    if (round % 4 == 0) HealthCheck(c, rec);

    if (!last_names.empty() && Chance(rng, 0.02)) {
      // The cell PC did not see the answer to its last push and sends it again.
      const auto start = Clock::now();
      auto r = c.client->AddPoints(last);
      rec.Record("AddPoints (retry)", start, r.status());
      if (r.ok()) {
        bool same = r->replayed() && r->points_size() == static_cast<int>(last_names.size());
        for (int i = 0; same && i < r->points_size(); ++i)
          same = r->points(i).name() == last_names[i];
        if (!same) rec.Fail("AddPoints (retry)", "a retried batch was not replayed as the first");
      }
    } else {
      v1::AddPointsRequest req;
      req.set_parent(session);
      req.set_request_id("load-" + std::to_string(index) + "-" + std::to_string(++batch));
      req.set_source("load_bench cell PC " + std::to_string(index));
      AddTruePoints(cell, Uniform(rng, 1, 10), rng, &req);
      const auto start = Clock::now();
      auto r = c.client->AddPoints(req);
      rec.Record("AddPoints", start, r.status());
      if (r.ok()) {
        if (r->replayed()) rec.Fail("AddPoints", "a new request id was replayed");
        session_points += r->points_size();
        rec.points_stored += r->points_size();
        last = req;
        last_names.clear();
        for (const auto& p : r->points()) last_names.push_back(p.name());
        ++adds_since_solve;
      }
    }

    if (adds_since_solve >= solve_every && session_points >= 6) {
      v1::SolveSessionRequest solve;
      solve.set_name(session);
      solve.set_label("load_bench");
      // Mostly OPTIMAL (the API's default before it became AUTO), as the
      // README's figures were measured.
      solve.mutable_options()->set_estimator(Chance(rng, 0.2) ? v1::AUTO : v1::OPTIMAL);
      const auto start = Clock::now();
      auto r = c.client->SolveSession(solve);
      rec.Record("SolveSession", start, r.status());
      adds_since_solve = 0;
      solve_every = Uniform(rng, 3, 5);
    }

    if (Chance(rng, 0.1)) {
      if (Chance(rng, 0.5)) {
        v1::ListCalibrationsRequest list;
        list.set_parent(cell.name);
        list.set_page_size(5);
        const auto start = Clock::now();
        auto r = c.client->ListCalibrations(list);
        rec.Record("ListCalibrations", start, r.status());
      } else {
        const auto start = Clock::now();
        auto r = c.client->GetCalibration(cell.name + "/calibrations/active");
        rec.Record("GetCalibration (active)", start, r.status());
      }
    }

    if (session_points >= session_target) {
      const auto start = Clock::now();
      auto closed = c.client->CloseSession(session);
      rec.Record("CloseSession", start, closed.status());
      session = open_session();
      session_points = 0;
      session_target = Uniform(rng, 20, 60);
      adds_since_solve = 0;
      last_names.clear();
    }
  }
}

// An engineer: reads history everywhere, activates on the cells it owns
// (cells i with i % engineers == index, so that no two engineers race to
// activate the same version, which would rightly fail with ALREADY_EXISTS).
void Engineer(const Run& run, int index, int engineers, Connection& c, Recorder& rec) {
  std::mt19937_64 rng(run.flags.seed * 7919u + 500009u + static_cast<uint64_t>(index));
  std::vector<int> owned;
  for (int i = index; i < static_cast<int>(run.cells.size()); i += engineers) owned.push_back(i);
  size_t next_owned = 0;
  for (int round = 0; Clock::now() < run.end; ++round) {
    if (round % 4 == 0) HealthCheck(c, rec);
    const CellSpec& cell = run.cells[Uniform(rng, 0, static_cast<int>(run.cells.size()) - 1)];

    v1::ListCalibrationsRequest list;
    list.set_parent(cell.name);
    list.set_page_size(20);
    list.set_view(Chance(rng, 0.2) ? v1::FULL : v1::BASIC);
    auto start = Clock::now();
    auto listed = c.client->ListCalibrations(list);
    rec.Record("ListCalibrations", start, listed.status());

    start = Clock::now();
    auto active = c.client->GetCalibration(cell.name + "/calibrations/active");
    rec.Record("GetCalibration (active)", start, active.status());

    if (listed.ok() && listed->calibrations_size() > 0) {
      const auto& pick = listed->calibrations(Uniform(rng, 0, listed->calibrations_size() - 1));
      start = Clock::now();
      auto got = c.client->GetCalibration(pick.name());
      rec.Record("GetCalibration", start, got.status());
    }

    if (!owned.empty() && round % 10 == 9) {
      const CellSpec& mine = run.cells[owned[next_owned++ % owned.size()]];
      v1::ListCalibrationsRequest candidates;
      candidates.set_parent(mine.name);
      candidates.set_state(v1::CANDIDATE);
      candidates.set_page_size(1);
      start = Clock::now();
      auto newest = c.client->ListCalibrations(candidates);
      rec.Record("ListCalibrations", start, newest.status());
      if (newest.ok() && newest->calibrations_size() == 1) {
        const std::string version = newest->calibrations(0).name();
        v1::CompareCalibrationsRequest compare;
        compare.set_name_a(mine.name + "/calibrations/active");
        compare.set_name_b(version);
        start = Clock::now();
        auto diff = c.client->CompareCalibrations(compare);
        rec.Record("CompareCalibrations", start, diff.status());
        start = Clock::now();
        auto activated = c.client->ActivateCalibration(version, "load_bench: newer candidate");
        rec.Record("ActivateCalibration", start, activated.status());
      }
    }
  }
}

// Creates the cell with a first session of kSetupPoints points, solved and
// activated, as cells in production have (so that GetCalibration(active) is
// never NOT_FOUND). Empty, or what failed.
std::string SetUpCell(Client& client, const CellSpec& spec, std::mt19937_64& rng) {
  v1::Cell cell;
  cell.set_display_name("load_bench " + spec.mount1 + ":" + spec.mount2);
  cell.mutable_robot1()->set_mount(spec.mount1);
  cell.mutable_robot2()->set_mount(spec.mount2);
  auto created = client.CreateCell(spec.name.substr(std::string("cells/").size()), cell);
  if (!created.ok()) return "CreateCell: " + created.status().message();
  auto session = client.CreateSession(spec.name, v1::Session());
  if (!session.ok()) return "CreateSession: " + session.status().message();
  v1::AddPointsRequest points;
  points.set_parent(session->name());
  AddTruePoints(spec, kSetupPoints, rng, &points);
  auto added = client.AddPoints(points);
  if (!added.ok()) return "AddPoints: " + added.status().message();
  v1::SolveSessionRequest solve;
  solve.set_name(session->name());
  auto solved = client.SolveSession(solve);
  if (!solved.ok()) return "SolveSession: " + solved.status().message();
  auto active = client.ActivateCalibration(solved->name(), "load_bench: initial");
  if (!active.ok()) return "ActivateCalibration: " + active.status().message();
  return {};
}

bool ParseFlags(int argc, char** argv, Flags* flags) {
  bool seconds_given = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--target" && has_value) {
      flags->target = argv[++i];
    } else if (arg == "--clients" && has_value) {
      flags->clients = std::atoi(argv[++i]);
    } else if (arg == "--seconds" && has_value) {
      flags->seconds = std::atof(argv[++i]);
      seconds_given = true;
    } else if (arg == "--seed" && has_value) {
      flags->seed = std::strtoull(argv[++i], nullptr, 10);
    } else if (arg == "--check") {
      flags->check = true;
    } else {
      return false;
    }
  }
  if (flags->check && !seconds_given) flags->seconds = kCheckSeconds;
  return flags->clients >= 1 && flags->clients <= 1000 && flags->seconds > 0;
}

// The latency vectors are sorted once before the table is printed.
using handclasp::testing::QuantileOfSorted;

// A "VmHWM:   123456 kB" line of /proc/<pid>/status, in MiB; -1 if unreadable.
double PeakMemoryMiB(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::atof(line.c_str() + 6) / 1024.0;
  }
  return -1;
}

double FileMiB(const std::string& path) {
  struct stat st {};
  return stat(path.c_str(), &st) == 0 ? static_cast<double>(st.st_size) / (1024.0 * 1024.0) : 0.0;
}

// The points stored in all sessions of the benchmark's cells.
int64_t StoredPoints(Client& client, const std::vector<CellSpec>& cells, std::string* error) {
  int64_t total = 0;
  for (const CellSpec& cell : cells) {
    v1::ListSessionsRequest list;
    list.set_parent(cell.name);
    list.set_page_size(1000);
    while (true) {
      auto page = client.ListSessions(list);
      if (!page.ok()) {
        *error = "ListSessions " + cell.name + ": " + page.status().message();
        return -1;
      }
      for (const auto& s : page->sessions()) total += s.point_count();
      if (page->next_page_token().empty()) break;
      list.set_page_token(page->next_page_token());
    }
  }
  return total;
}

int CheckRatios(const std::map<std::string, std::vector<double>>& latency_ms) {
  std::printf("\n");
  const auto check = latency_ms.find(kCheck);
  const double check_p50 = check == latency_ms.end() ? 0 : QuantileOfSorted(check->second, 0.50);
  int failed = 0;
  for (const std::string& method : kReadMethods) {
    const auto it = latency_ms.find(method);
    // A read that never ran (or no Check) fails: NaN is not <= the ceiling.
    const double ratio = it != latency_ms.end() && check_p50 > 0
                             ? QuantileOfSorted(it->second, 0.50) / check_p50
                             : std::nan("");
    const bool pass = ratio <= kCheckReadOverCheckCeiling;
    std::printf("%s %s p50 / Check p50: %.2f %s %.2f (README: reads p50 2-3x the Check)\n",
                pass ? "PASS" : "FAIL", method.c_str(), ratio, pass ? "<=" : ">",
                kCheckReadOverCheckCeiling);
    if (!pass) ++failed;
  }
  return failed;
}

}  // namespace

int main(int argc, char** argv) {
  Flags flags;
  if (!ParseFlags(argc, argv, &flags)) {
    std::fprintf(
        stderr,
        "usage: load_bench [--target HOST:PORT] [--clients N (1..1000, default 32)]\n"
        "                  [--seconds S (default 180; 5 with --check)] [--seed N (default 1)]\n"
        "                  [--check]\n");
    return 2;
  }
  std::string dir;
  std::string db_path;
  std::unique_ptr<handclasp::testing::ServerProcess> server;
  if (flags.target.empty()) {
    dir = handclasp::testing::MakeTempDir();
    db_path = dir + "/load.db";
    server = std::make_unique<handclasp::testing::ServerProcess>(dir, db_path);
    std::string error;
    if (!server->Start(&error) || !server->WaitServing()) {
      std::fprintf(stderr, "cannot start handclaspd: %s\n", error.c_str());
      handclasp::testing::RemoveDir(dir);
      return 1;
    }
    flags.target = server->target();
  }

  const int engineers = flags.clients / 4;
  const int cell_pcs = flags.clients - engineers;
  Run run;
  run.flags = flags;
  // Unique cell ids per run, so that --target can point at a used server.
  const std::string run_id = std::to_string(
      std::chrono::system_clock::now().time_since_epoch().count() / 1000 % 100000000);
  std::mt19937_64 setup_rng(flags.seed);
  ConnectionOptions setup_options;
  setup_options.target = flags.target;
  setup_options.actor = "load_bench-setup";
  setup_options.timeout = std::chrono::seconds(60);
  auto setup = std::make_unique<Client>(setup_options);
  int status = 0;
  for (int i = 0; i < cell_pcs && status == 0; ++i) {
    run.cells.push_back(
        MakeCellSpec("cells/load-" + run_id + "-" + std::to_string(i), i, setup_rng));
    const std::string error = SetUpCell(*setup, run.cells.back(), setup_rng);
    if (!error.empty()) {
      std::fprintf(stderr, "setting up %s: %s\n", run.cells.back().name.c_str(), error.c_str());
      status = 1;
    }
  }
  if (status != 0) {
    setup.reset();
    if (server) server->Terminate();
    if (!dir.empty()) handclasp::testing::RemoveDir(dir);
    return status;
  }

  // Every client connected first (in parallel: each waits for READY).
  std::vector<Connection> connections(flags.clients);
  std::vector<std::string> connect_errors(flags.clients);
  {
    std::vector<std::thread> connecting;
    for (int i = 0; i < flags.clients; ++i) {
      const std::string actor = i < cell_pcs ? "cell-pc-" + std::to_string(i)
                                             : "engineer-" + std::to_string(i - cell_pcs);
      connecting.emplace_back([&connections, &connect_errors, &flags, i, actor] {
        connections[i] = Connect(flags.target, actor, &connect_errors[i]);
      });
    }
    for (auto& t : connecting) t.join();
  }
  for (const std::string& e : connect_errors) {
    if (!e.empty()) {
      std::fprintf(stderr, "connecting: %s\n", e.c_str());
      status = 1;
    }
  }
  if (status != 0) {
    connections.clear();
    setup.reset();
    if (server) server->Terminate();
    if (!dir.empty()) handclasp::testing::RemoveDir(dir);
    return status;
  }

  std::vector<Recorder> recorders(flags.clients);
  const auto start = Clock::now();
  run.end = start + std::chrono::milliseconds(static_cast<int64_t>(flags.seconds * 1000.0));
  std::vector<std::thread> threads;
  threads.reserve(cell_pcs);
  for (int i = 0; i < cell_pcs; ++i) {
    threads.emplace_back(
        [&run, &connections, &recorders, i] { CellPc(run, i, connections[i], recorders[i]); });
  }
  for (int e = 0; e < engineers; ++e) {
    threads.emplace_back([&run, &connections, &recorders, e, engineers, cell_pcs] {
      Engineer(run, e, engineers, connections[cell_pcs + e], recorders[cell_pcs + e]);
    });
  }
  for (auto& t : threads) t.join();
  connections.clear();  // the server's graceful shutdown waits for clients to go
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();

  Recorder all;
  for (Recorder& r : recorders) {
    for (auto& [method, v] : r.latency_ms) {
      auto& into = all.latency_ms[method];
      into.insert(into.end(), v.begin(), v.end());
    }
    for (const auto& [method, n] : r.errors) all.errors[method] += n;
    for (const auto& line : r.error_lines) {
      if (all.error_lines.size() < kMaxErrorLines) all.error_lines.push_back(line);
    }
    all.points_stored += r.points_stored;
  }
  for (auto& [method, v] : all.latency_ms) std::sort(v.begin(), v.end());

  std::string count_error;
  const int64_t stored = StoredPoints(*setup, run.cells, &count_error);
  const int64_t expected =
      all.points_stored + static_cast<int64_t>(run.cells.size()) * kSetupPoints;
  const double peak_mib = server ? PeakMemoryMiB(server->pid()) : -1;
  const double db_mib = db_path.empty() ? 0 : FileMiB(db_path);
  const double wal_mib = db_path.empty() ? 0 : FileMiB(db_path + "-wal");

  std::printf(
      "load_bench: %d clients (%d cell PCs on %d cells, %d engineers), each on its own "
      "connection, closed loop, %.0f s, seed %llu, server %s%s\n\n",
      flags.clients, cell_pcs, cell_pcs, engineers, elapsed_s,
      static_cast<unsigned long long>(flags.seed), flags.target.c_str(),
      !server ? ""
      : handclasp::testing::TestEngineIsPostgres()
          ? " (handclaspd started here, fresh PostgreSQL database)"
          : " (handclaspd started here, fresh SQLite file)");
  const std::vector<double>& check = all.latency_ms[kCheck];
  const double check_p50 = QuantileOfSorted(check, 0.50), check_p99 = QuantileOfSorted(check, 0.99);
  std::printf("%-26s %9s %7s %9s %9s %9s %10s %10s %9s\n", "method", "calls", "errors", "p50 ms",
              "p99 ms", "max ms", "p50/Check", "p99/Check", "calls/s");
  int64_t total_calls = 0, total_errors = 0;
  for (const std::string& method : kMethodOrder) {
    const auto it = all.latency_ms.find(method);
    if (it == all.latency_ms.end()) continue;
    const std::vector<double>& v = it->second;
    const int64_t errors = all.errors[method];
    total_calls += static_cast<int64_t>(v.size());
    total_errors += errors;
    const double p50 = QuantileOfSorted(v, 0.50), p99 = QuantileOfSorted(v, 0.99);
    std::printf("%-26s %9zu %7lld %9.2f %9.2f %9.2f %10.2f %10.2f %9.1f\n", method.c_str(),
                v.size(), static_cast<long long>(errors), p50, p99, v.back(),
                check_p50 > 0 ? p50 / check_p50 : 0.0, check_p99 > 0 ? p99 / check_p99 : 0.0,
                static_cast<double>(v.size()) / elapsed_s);
  }
  std::printf("%-26s %9lld %7lld %9s %9s %9s %10s %10s %9.1f\n\n", "total",
              static_cast<long long>(total_calls), static_cast<long long>(total_errors), "", "", "",
              "", "", static_cast<double>(total_calls) / elapsed_s);

  if (count_error.empty()) {
    std::printf("points: %lld stored, %lld acknowledged (incl. %d set-up points per cell)%s\n",
                static_cast<long long>(stored), static_cast<long long>(expected), kSetupPoints,
                stored == expected ? "" : "  <-- MISMATCH");
  } else {
    std::printf("points: cannot count the stored points: %s\n", count_error.c_str());
  }
  if (peak_mib >= 0) {
    std::printf("server peak memory (VmHWM): %.1f MiB\n", peak_mib);
  } else {
    std::printf("server peak memory: n/a (server not started here)\n");
  }
  if (!all.error_lines.empty()) {
    std::printf("\nerrors (first %d):\n", kMaxErrorLines);
    for (const auto& line : all.error_lines) std::printf("  %s\n", line.c_str());
  }
  if (total_errors > 0 || !count_error.empty() || stored != expected) status = 1;
  if (flags.check) {
    const int failed = CheckRatios(all.latency_ms);
    std::printf("%s errors and stored points: %lld errors, %lld stored, %lld acknowledged\n",
                status == 0 ? "PASS" : "FAIL", static_cast<long long>(total_errors),
                static_cast<long long>(stored), static_cast<long long>(expected));
    if (failed > 0) status = 1;
  }

  // The server's graceful shutdown waits for connected clients to go away.
  setup.reset();
  if (server) {
    const int code = server->Terminate(std::chrono::seconds(30));
    if (code != 0) {
      std::fprintf(stderr, "handclaspd exited with %d\n", code);
      status = 1;
    }
    if (handclasp::testing::TestEngineIsPostgres()) {
      std::printf("database: PostgreSQL (%s)\n",
                  handclasp::testing::TestDatabaseFor(db_path).c_str());
    } else {
      // After a clean shutdown the WAL is checkpointed into the file.
      std::printf(
          "database: %.1f MiB file + %.1f MiB WAL at the end of the load; %.1f MiB after "
          "shutdown\n",
          db_mib, wal_mib, FileMiB(db_path) + FileMiB(db_path + "-wal"));
    }
    handclasp::testing::RemoveDir(dir);
  } else {
    std::printf("database size: n/a (server not started here)\n");
  }
  return status;
}
