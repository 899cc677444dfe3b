// The server's bounds on solves (issue 12), end to end: the real handclaspd
// on a loopback port with a fresh SQLite file, driven by the client library
// (and the raw stub where a test needs to cancel a call or read trailing
// metadata).
//
// Most tests start the server with the test-only failpoint
// HANDCLASP_FAILPOINT_SOLVE_DELAY_MS (server/solve_pool.h): every solve
// first spends that long polling its stop check, as a slow solve in a core
// that polls would, so deadlines, cancellation, the queue and SIGTERM are
// tested independently of how fast the core is. What the server did with a
// call whose client already gave up (its duration, its code, its message) is
// read from the server's own log line for the call.
#include <gtest/gtest.h>
#include <sched.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "core/point_pair.h"
#include "core/rotation.h"
#include "tests/bench/quantile.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using testing::ServerProcess;
using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// n floor:wall handclasp points with 0.05 mm noise.
std::vector<PointPair> MakePoints(int n, int salt = 0) {
  const Eigen::Matrix3d b1_R_b2 = Rz(DegToRad(30.0)) * Ry(DegToRad(90.0)) * Rz(DegToRad(-50.0));
  const Eigen::Vector3d b1_t_b2_mm(1500.0, -200.0, 800.0);
  std::mt19937 rng(4321 + salt);
  std::uniform_real_distribution<double> pos(-800.0, 800.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  std::vector<PointPair> points;
  for (int i = 0; i < n; ++i) {
    PointPair p;
    p.b2_p_mm = Eigen::Vector3d(pos(rng), pos(rng), pos(rng) + 1000.0);
    p.b1_p_mm =
        b1_R_b2 * p.b2_p_mm + b1_t_b2_mm + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    points.push_back(p);
  }
  return points;
}

v1::AddPointsRequest AddRequest(const std::string& session, const std::vector<PointPair>& points) {
  v1::AddPointsRequest request;
  request.set_parent(session);
  for (const auto& p : points) {
    v1::Point* out = request.add_points();
    out->mutable_b1_p_mm()->set_x(p.b1_p_mm.x());
    out->mutable_b1_p_mm()->set_y(p.b1_p_mm.y());
    out->mutable_b1_p_mm()->set_z(p.b1_p_mm.z());
    out->mutable_b2_p_mm()->set_x(p.b2_p_mm.x());
    out->mutable_b2_p_mm()->set_y(p.b2_p_mm.y());
    out->mutable_b2_p_mm()->set_z(p.b2_p_mm.z());
  }
  return request;
}

v1::SolveSessionRequest SolveRequest(const std::string& session, bool validate_only = false) {
  v1::SolveSessionRequest request;
  request.set_name(session);
  request.set_validate_only(validate_only);
  return request;
}

// One "SolveSession ..." line of the server's log (handler.cc).
struct SolveLogLine {
  std::string code;
  double duration_ms = 0;
  std::string message;
};

std::vector<SolveLogLine> SolveLogLines(const std::string& log) {
  static const std::regex kLine(
      R"re(SolveSession cell=\S+ code=(\S+) duration_ms=([0-9.]+)[^\n]*?(?:msg="([^\n]*)")?\n)re");
  std::vector<SolveLogLine> lines;
  for (auto it = std::sregex_iterator(log.begin(), log.end(), kLine); it != std::sregex_iterator();
       ++it) {
    lines.push_back({(*it)[1].str(), std::stod((*it)[2].str()), (*it)[3].str()});
  }
  return lines;
}

double P50(const std::vector<double>& samples_ms) { return testing::Quantile(samples_ms, 0.50); }
double P99(const std::vector<double>& samples_ms) { return testing::Quantile(samples_ms, 0.99); }

class SolvePoolE2eTest : public ::testing::Test {
 protected:
  void TearDown() override {
    client_.reset();
    server_.reset();  // SIGKILLs a server still running
    if (!HasFailure() && !dir_.empty()) testing::RemoveDir(dir_);
  }

  // Starts handclaspd with `args`, with every solve delayed by `delay_ms`
  // (the failpoint; 0: none).
  void StartServer(std::vector<std::string> args, int delay_ms) {
#ifndef HANDCLASP_TEST_FAILPOINTS
    if (delay_ms > 0) GTEST_SKIP() << "handclaspd was built without HANDCLASP_TEST_FAILPOINTS";
#endif
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    server_ = std::make_unique<ServerProcess>(dir_, dir_ + "/var/handclasp.db");
    server_->set_extra_args(std::move(args));
    if (delay_ms > 0) {
      server_->set_extra_env({"HANDCLASP_FAILPOINT_SOLVE_DELAY_MS=" + std::to_string(delay_ms)});
    }
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
    client_ = MakeClient(std::chrono::seconds(20));
  }

  std::unique_ptr<Client> MakeClient(std::chrono::milliseconds timeout,
                                     bool wait_when_busy = true) const {
    ConnectionOptions options;
    options.target = server_->target();
    options.timeout = timeout;
    options.retry.wait_when_busy = wait_when_busy;
    options.actor = "solve-pool-e2e";
    return std::make_unique<Client>(options);
  }

  std::unique_ptr<v1::HandclaspService::Stub> RawStub() const {
    return v1::HandclaspService::NewStub(
        grpc::CreateChannel(server_->target(), grpc::InsecureChannelCredentials()));
  }

  // A floor:wall cell "c1" (once) and a new session on it with `n` points.
  std::string SessionWithPoints(int n, int salt = 0) {
    if (!cell_created_) {
      v1::Cell cell;
      cell.mutable_robot1()->set_mount("floor");
      cell.mutable_robot2()->set_mount("wall");
      auto created = client_->CreateCell("c1", cell);
      EXPECT_TRUE(created.ok()) << created.status().message();
      cell_created_ = true;
    }
    auto session = client_->CreateSession("cells/c1", v1::Session());
    EXPECT_TRUE(session.ok()) << session.status().message();
    if (!session.ok()) return {};
    if (n > 0) {
      auto added = client_->AddPoints(AddRequest(session->name(), MakePoints(n, salt)));
      EXPECT_TRUE(added.ok()) << added.status().message();
    }
    return session->name();
  }

  int CalibrationCount() {
    v1::ListCalibrationsRequest request;
    request.set_parent("cells/c1");
    auto page = client_->ListCalibrations(request);
    EXPECT_TRUE(page.ok()) << page.status().message();
    return page.ok() ? page->calibrations_size() : -1;
  }

  // The server's log lines of SolveSession calls that ended with `code`,
  // waiting up to `timeout` for at least `count` of them.
  std::vector<SolveLogLine> WaitForSolveLines(const std::string& code, size_t count,
                                              std::chrono::milliseconds timeout) {
    const auto end = Clock::now() + timeout;
    std::vector<SolveLogLine> matching;
    while (true) {
      matching.clear();
      for (const auto& line : SolveLogLines(server_->stderr_text())) {
        if (line.code == code) matching.push_back(line);
      }
      if (matching.size() >= count || Clock::now() >= end) return matching;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Client> client_;
  bool cell_created_ = false;
};

// (a) A solve whose 1 s deadline passes stops within 100 ms, answers
// DEADLINE_EXCEEDED and stores nothing, where the same solve with time
// enough stores a version.
TEST_F(SolvePoolE2eTest, DeadlineStopsASlowSolveWhichStoresNothing) {
  constexpr int kDelayMs = 1500;
  StartServer({"--solve-threads", "1"}, kDelayMs);
  const std::string session = SessionWithPoints(12);
  ASSERT_FALSE(session.empty());

  auto first = client_->SolveSession(SolveRequest(session));
  ASSERT_TRUE(first.ok()) << first.status().message();
  ASSERT_EQ(CalibrationCount(), 1);

  const auto start = Clock::now();
  auto late = MakeClient(std::chrono::seconds(1))->SolveSession(SolveRequest(session));
  const double client_ms = MsSince(start);
  EXPECT_EQ(late.status().code(), StatusCode::kDeadlineExceeded) << late.status().message();
  EXPECT_LT(client_ms, 1500.0);

  // The server stopped the solve at its deadline instead of finishing it.
  const auto lines = WaitForSolveLines("DEADLINE_EXCEEDED", 1, std::chrono::seconds(3));
  ASSERT_EQ(lines.size(), 1u) << server_->stderr_text();
  EXPECT_LE(lines[0].duration_ms, 1000.0 + 100.0) << "the solve did not stop at its deadline";
  EXPECT_NE(lines[0].message.find("deadline passed"), std::string::npos) << lines[0].message;
  EXPECT_NE(lines[0].message.find("nothing was stored"), std::string::npos) << lines[0].message;

  // Past the time the unstopped solve would have needed: still one version.
  std::this_thread::sleep_for(std::chrono::milliseconds(kDelayMs + 300) -
                              std::chrono::milliseconds(static_cast<int64_t>(client_ms)));
  EXPECT_EQ(CalibrationCount(), 1);
}

// A solve still waiting for a free solver when its deadline passes is
// withdrawn at the deadline and never starts.
TEST_F(SolvePoolE2eTest, QueuedSolvePastItsDeadlineNeverStarts) {
  constexpr int kDelayMs = 1500;
  StartServer({"--solve-threads", "1", "--solve-queue", "2"}, kDelayMs);
  const std::string session = SessionWithPoints(12);
  ASSERT_FALSE(session.empty());

  std::optional<StatusOr<v1::Calibration>> running;
  std::thread first([&] { running = client_->SolveSession(SolveRequest(session)); });
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the first one holds the solver
  auto queued = MakeClient(std::chrono::seconds(1))->SolveSession(SolveRequest(session));
  first.join();
  EXPECT_EQ(queued.status().code(), StatusCode::kDeadlineExceeded) << queued.status().message();
  ASSERT_TRUE(running->ok()) << running->status().message();

  const auto lines = WaitForSolveLines("DEADLINE_EXCEEDED", 1, std::chrono::seconds(3));
  ASSERT_EQ(lines.size(), 1u) << server_->stderr_text();
  // Answered at its deadline, not when the solver became free (1.5 s).
  EXPECT_LE(lines[0].duration_ms, 1000.0 + 100.0) << lines[0].message;
  EXPECT_NE(lines[0].message.find("never started"), std::string::npos) << lines[0].message;
  EXPECT_EQ(CalibrationCount(), 1);
}

// A cancelled call's solve stops within 100 ms and stores nothing.
TEST_F(SolvePoolE2eTest, CancelledSolveStopsAndStoresNothing) {
  StartServer({"--solve-threads", "1"}, /*delay_ms=*/3000);
  const std::string session = SessionWithPoints(12);
  ASSERT_FALSE(session.empty());

  auto stub = RawStub();
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  v1::Calibration response;
  grpc::Status status;
  std::thread call(
      [&] { status = stub->SolveSession(&context, SolveRequest(session), &response); });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  context.TryCancel();
  call.join();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::CANCELLED);

  const auto lines = WaitForSolveLines("CANCELLED", 1, std::chrono::seconds(5));
  ASSERT_EQ(lines.size(), 1u) << server_->stderr_text();
  // Cancelled 300 ms in; stopped well before the 3 s solve would end.
  EXPECT_LE(lines[0].duration_ms, 300.0 + 300.0) << lines[0].message;
  EXPECT_NE(lines[0].message.find("cancelled"), std::string::npos) << lines[0].message;
  std::this_thread::sleep_for(std::chrono::milliseconds(3000));
  EXPECT_EQ(CalibrationCount(), 0);
}

// A full pool refuses at once: RESOURCE_EXHAUSTED saying how busy the server
// is and when to retry, with the hint in grpc-retry-pushback-ms.
TEST_F(SolvePoolE2eTest, FullQueueRefusesAtOnceWithARetryHint) {
  StartServer({"--solve-threads", "1", "--solve-queue", "1"}, /*delay_ms=*/1500);
  const std::string session = SessionWithPoints(12);
  ASSERT_FALSE(session.empty());

  constexpr int kCalls = 4;
  struct Outcome {
    grpc::Status status;
    double ms = 0;
    std::string pushback_ms;
  };
  std::vector<Outcome> outcomes(kCalls);
  std::vector<std::thread> threads;
  auto stub = RawStub();
  std::atomic<int> ready{0};
  threads.reserve(kCalls);
  for (int i = 0; i < kCalls; ++i) {
    threads.emplace_back([&, i] {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
      v1::Calibration response;
      ++ready;
      while (ready.load() < kCalls) std::this_thread::yield();
      const auto start = Clock::now();
      outcomes[i].status = stub->SolveSession(&context, SolveRequest(session, true), &response);
      outcomes[i].ms = MsSince(start);
      const auto& trailers = context.GetServerTrailingMetadata();
      if (auto it = trailers.find("grpc-retry-pushback-ms"); it != trailers.end()) {
        outcomes[i].pushback_ms.assign(it->second.data(), it->second.size());
      }
    });
  }
  for (auto& t : threads) t.join();

  int solved = 0, refused = 0;
  for (const Outcome& o : outcomes) {
    if (o.status.ok()) {
      ++solved;
      continue;
    }
    ASSERT_EQ(o.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << o.status.error_message();
    ++refused;
    EXPECT_LT(o.ms, 1000.0) << "refused only after waiting";
    EXPECT_NE(o.status.error_message().find("busy solving 2 sessions"), std::string::npos)
        << o.status.error_message();
    EXPECT_NE(o.status.error_message().find("retry in about"), std::string::npos)
        << o.status.error_message();
    ASSERT_FALSE(o.pushback_ms.empty()) << "no grpc-retry-pushback-ms trailer";
    EXPECT_GE(std::stoi(o.pushback_ms), 1000);
  }
  // One running and one waiting were admitted; the other two were refused.
  EXPECT_EQ(solved, 2);
  EXPECT_EQ(refused, 2);
}

// The client library waits out a full pool: a validate_only SolveSession
// refused as busy is tried again after the server's retry hint and solves
// once the pool has room, where the same call with wait_when_busy = false
// gets the refusal at once, and a call whose deadline ends before the hint
// gets it before its deadline.
TEST_F(SolvePoolE2eTest, TheClientWaitsForABusyPoolWithinItsDeadline) {
  StartServer({"--solve-threads", "1", "--solve-queue", "1"}, /*delay_ms=*/1500);
  const std::string session = SessionWithPoints(12);
  ASSERT_FALSE(session.empty());

  // One solve running and one waiting fill the pool for about 3 s.
  auto stub = RawStub();
  std::vector<std::thread> fillers;
  std::vector<grpc::Status> filler_status(2);
  for (int i = 0; i < 2; ++i) {
    fillers.emplace_back([&, i] {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
      v1::Calibration response;
      filler_status[i] = stub->SolveSession(&context, SolveRequest(session, true), &response);
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // admitted in order
  }

  auto start = Clock::now();
  auto refused = MakeClient(std::chrono::seconds(20), /*wait_when_busy=*/false)
                     ->SolveSession(SolveRequest(session, true));
  EXPECT_EQ(refused.status().code(), StatusCode::kResourceExhausted) << refused.status().message();
  EXPECT_LT(MsSince(start), 1000.0);

  // A deadline shorter than the hint (at least 1 s): the refusal comes back
  // before the deadline, not as DEADLINE_EXCEEDED.
  start = Clock::now();
  auto short_deadline =
      MakeClient(std::chrono::milliseconds(700))->SolveSession(SolveRequest(session, true));
  EXPECT_EQ(short_deadline.status().code(), StatusCode::kResourceExhausted)
      << short_deadline.status().message();
  EXPECT_LT(MsSince(start), 700.0);

  start = Clock::now();
  auto waited = MakeClient(std::chrono::seconds(20))->SolveSession(SolveRequest(session, true));
  const double waited_ms = MsSince(start);
  EXPECT_TRUE(waited.ok()) << waited.status().message();
  EXPECT_GE(waited_ms, 1000.0) << "it should have waited for the pool";

  for (auto& t : fillers) t.join();
  for (const auto& s : filler_status) EXPECT_TRUE(s.ok()) << s.error_message();
}

// (b) 16 clients solving at once on a 2-thread pool do not slow AddPoints
// down: its p99 stays within 3x of its p99 on the idle server, measured first
// in the same test (idle and loaded windows alternate, idle first), plus
// kSlackMs. The slack is for what a shared 2-core host does to a 1 ms tail
// when both cores are busy (the CI host once saw a little over 3x); what
// the bound on the pool prevents is a call waiting for an RPC thread that a
// solve holds, hundreds of milliseconds at least (without the bound every
// AddPoints of the loaded window runs into its 10 s deadline). Each
// solve is 1,000 points with the robust estimator (real CPU: today about
// 0.3 s of it) after 300 ms of the failpoint, so that the pool stays full
// and the test keeps its load when the core gets faster. --max-threads 16,
// so that solves left to wait on RPC threads without a bound would take
// every thread. Refused clients back off as the answer says (with jitter).
// The solves are validate_only so that they load the pool and the CPU, not
// the store's write lock.
TEST_F(SolvePoolE2eTest, AddPointsKeepsItsLatencyWhileSixteenClientsSolve) {
  StartServer({"--solve-threads", "2", "--solve-queue", "2", "--max-threads", "16"},
              /*delay_ms=*/300);
  const std::string solve_session = SessionWithPoints(1000);
  const std::string add_session = SessionWithPoints(0);
  ASSERT_FALSE(solve_session.empty());
  ASSERT_FALSE(add_session.empty());

  // The 16 clients, paused until a loaded window begins.
  constexpr int kSolvers = 16;
  std::atomic<bool> stop{false}, paused{true};
  std::atomic<int> in_flight{0}, solved{0}, refused{0}, other{0};
  std::string other_message;
  std::mutex message_mutex;
  std::vector<std::thread> solvers;
  solvers.reserve(kSolvers);
  for (int i = 0; i < kSolvers; ++i) {
    solvers.emplace_back([&, i] {
      // The test counts the refusals and backs off itself.
      auto solver = MakeClient(std::chrono::seconds(60), /*wait_when_busy=*/false);
      v1::SolveSessionRequest request = SolveRequest(solve_session, /*validate_only=*/true);
      request.mutable_options()->set_estimator(v1::ROBUST);
      std::mt19937 rng(i);
      std::uniform_int_distribution<int> jitter_ms(0, 500);
      static const std::regex kRetry(R"(retry in about ([0-9]+) s)");
      auto sleep_until = [&](Clock::time_point until) {
        while (!stop.load() && !paused.load() && Clock::now() < until) {
          std::this_thread::sleep_for(std::chrono::milliseconds(10));
        }
      };
      while (!stop.load()) {
        if (paused.load()) {
          std::this_thread::sleep_for(std::chrono::milliseconds(10));
          continue;
        }
        // Clients that start apart, as real ones do (16 calls in the same
        // instant could take every one of the 16 threads for a moment).
        sleep_until(Clock::now() + std::chrono::milliseconds(25 * i));
        while (!stop.load() && !paused.load()) {
          ++in_flight;
          auto c = solver->SolveSession(request);
          --in_flight;
          std::smatch retry;
          if (c.ok()) {
            ++solved;
          } else if (c.status().code() == StatusCode::kResourceExhausted &&
                     c.status().message().find("busy solving") != std::string::npos &&
                     std::regex_search(c.status().message(), retry, kRetry)) {
            // As a well-behaved client: back off as the answer says, with jitter.
            ++refused;
            sleep_until(Clock::now() + std::chrono::seconds(std::stoi(retry[1].str())) +
                        std::chrono::milliseconds(jitter_ms(rng)));
          } else {
            ++other;
            std::lock_guard<std::mutex> lock(message_mutex);
            other_message = c.status().ToString();
          }
        }
      }
    });
  }
  struct JoinSolvers {
    std::atomic<bool>& stop;
    std::vector<std::thread>& threads;
    ~JoinSolvers() {
      stop = true;
      for (auto& t : threads) t.join();
    }
  } join_solvers{stop, solvers};

  // Idle and loaded windows alternate, idle first, so that a change in the
  // host's own load (other processes) falls on both alike.
  constexpr int kRounds = 4;
  constexpr int kSamplesPerWindow = 250;  // 1000 of each: p99 is the 10th worst
  auto adder = MakeClient(std::chrono::seconds(10));
  int salt = 1;
  auto measure = [&](std::vector<double>* samples_ms) {
    for (int i = 0; i < kSamplesPerWindow; ++i) {
      const auto start = Clock::now();
      auto added = adder->AddPoints(AddRequest(add_session, MakePoints(1, salt++)));
      samples_ms->push_back(MsSince(start));
      ASSERT_TRUE(added.ok()) << added.status().message();
    }
  };
  std::vector<double> idle_ms, loaded_ms;
  int solved_while_loaded = 0;
  for (int round = 0; round < kRounds; ++round) {
    // Idle: no solve in flight (the paused clients' last ones answered).
    paused = true;
    const auto drain_end = Clock::now() + std::chrono::seconds(30);
    while (in_flight.load() > 0 && Clock::now() < drain_end) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ASSERT_EQ(in_flight.load(), 0);
    measure(&idle_ms);
    ASSERT_FALSE(HasFatalFailure());

    const int solved_before = solved.load();
    paused = false;
    std::this_thread::sleep_for(std::chrono::milliseconds(800));  // all started, the pool full
    measure(&loaded_ms);
    ASSERT_FALSE(HasFatalFailure());
    solved_while_loaded += solved.load() - solved_before;
  }

  const double idle_p99_ms = P99(idle_ms);
  const double loaded_p99_ms = P99(loaded_ms);
  std::printf(
      "AddPoints p50/p99: idle %.2f/%.2f ms, while %d clients solve %.2f/%.2f ms (p99 ratio "
      "%.2f); %d solves in the loaded windows, %d refused as busy\n",
      P50(idle_ms), idle_p99_ms, kSolvers, P50(loaded_ms), loaded_p99_ms,
      loaded_p99_ms / idle_p99_ms, solved_while_loaded, refused.load());
  RecordProperty("idle_p99_us", static_cast<int>(idle_p99_ms * 1000));
  RecordProperty("loaded_p99_us", static_cast<int>(loaded_p99_ms * 1000));
  EXPECT_EQ(other.load(), 0) << other_message;
  EXPECT_GT(solved_while_loaded, 0) << "the solves did not run while loaded";
  EXPECT_GT(refused.load(), 0) << "16 clients on 2 threads + 2 queued: some must be refused";
  constexpr double kSlackMs = 5.0;
  EXPECT_LE(loaded_p99_ms, 3.0 * idle_p99_ms + kSlackMs);
}

// (c) SIGTERM during a long solve: the grace period passes, the running
// solve and the queued one are stopped (CANCELLED, saying why), nothing is
// stored, and the process exits 0 within the grace period plus a margin.
TEST_F(SolvePoolE2eTest, SigtermDuringASolveExitsWithinTheGracePeriod) {
  constexpr double kGraceS = 1.0;
  StartServer({"--solve-threads", "1", "--solve-queue", "1", "--shutdown-grace", "1"},
              /*delay_ms=*/20000);
  const std::string session = SessionWithPoints(12);
  ASSERT_FALSE(session.empty());

  std::vector<std::optional<StatusOr<v1::Calibration>>> results(2);
  std::vector<std::thread> calls;
  calls.reserve(2);
  for (int i = 0; i < 2; ++i) {
    calls.emplace_back([&, i] {
      results[i] = MakeClient(std::chrono::seconds(30))->SolveSession(SolveRequest(session));
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // one running, one queued
  const auto start = Clock::now();
  const int exit_code = server_->Terminate(std::chrono::seconds(25));
  const double exit_ms = MsSince(start);
  for (auto& t : calls) t.join();
  EXPECT_EQ(exit_code, 0) << server_->stderr_text();
  EXPECT_LE(exit_ms, kGraceS * 1000.0 + 1000.0) << "did not stop the solve after the grace";
  std::printf("SIGTERM to exit: %.0f ms (grace %.0f ms)\n", exit_ms, kGraceS * 1000.0);
  for (const auto& r : results) {
    ASSERT_TRUE(r.has_value());
    EXPECT_EQ(r->status().code(), StatusCode::kCancelled) << r->status().message();
    EXPECT_NE(r->status().message().find("shutting down"), std::string::npos)
        << r->status().message();
  }

  std::string error;
  ASSERT_TRUE(server_->Start(&error)) << error;
  ASSERT_TRUE(server_->WaitServing());
  client_ = MakeClient(std::chrono::seconds(10));
  EXPECT_EQ(CalibrationCount(), 0);
}

// The scheduling policy (field 41 of /proc/PID/task/TID/stat) of each of
// the process's threads.
std::vector<int> ThreadPolicies(pid_t pid) {
  std::vector<int> policies;
  const std::string tasks = "/proc/" + std::to_string(pid) + "/task";
  for (const auto& entry : std::filesystem::directory_iterator(tasks)) {
    std::ifstream in(entry.path() / "stat");
    std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t comm_end = stat.rfind(')');  // the name may hold spaces
    if (comm_end == std::string::npos) continue;
    std::istringstream fields(stat.substr(comm_end + 2));  // from field 3
    std::string field;
    for (int i = 3; i <= 41 && (fields >> field); ++i) {
      if (i == 41) policies.push_back(std::stoi(field));
    }
  }
  return policies;
}

// The solver threads run under SCHED_IDLE, so that the other calls preempt
// them; --solve-priority normal keeps the normal policy.
TEST_F(SolvePoolE2eTest, SolversRunUnderSchedIdleUnlessAskedOtherwise) {
  StartServer({"--solve-threads", "3"}, 0);
  std::vector<int> policies;
  for (int i = 0; i < 100; ++i) {  // the workers set their policy as they start
    policies = ThreadPolicies(server_->pid());
    if (std::count(policies.begin(), policies.end(), SCHED_IDLE) >= 3) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(std::count(policies.begin(), policies.end(), SCHED_IDLE), 3);
  ASSERT_EQ(server_->Terminate(), 0);

  server_->set_extra_args({"--solve-threads", "3", "--solve-priority", "normal"});
  std::string error;
  ASSERT_TRUE(server_->Start(&error)) << error;
  policies = ThreadPolicies(server_->pid());
  EXPECT_EQ(std::count(policies.begin(), policies.end(), SCHED_IDLE), 0);
  EXPECT_EQ(std::count(policies.begin(), policies.end(), SCHED_OTHER),
            static_cast<long>(policies.size()));
}

// Solves may hold at most half of --max-threads: flags asking for more are
// refused at start, naming them; the defaults shrink to fit.
TEST_F(SolvePoolE2eTest, RefusesASolvePoolTakingMoreThanHalfTheThreads) {
  StartServer({"--max-threads", "8"}, 0);  // the defaults, shrunk to fit 4
  std::smatch sizes;
  const std::string log = server_->stderr_text();
  ASSERT_TRUE(std::regex_search(
      log, sizes, std::regex(R"(solve pool: ([0-9]+) thread\(s\), at most ([0-9]+))")))
      << log;
  EXPECT_GE(std::stoi(sizes[1].str()), 1);
  EXPECT_LE(std::stoi(sizes[1].str()) + std::stoi(sizes[2].str()), 4);
  ASSERT_EQ(server_->Terminate(), 0);

  server_->set_extra_args({"--max-threads", "8", "--solve-threads", "2", "--solve-queue", "3"});
  std::string error;
  EXPECT_FALSE(server_->Start(&error));
  EXPECT_NE(error.find("status 2"), std::string::npos) << error;
  EXPECT_NE(error.find("--solve-threads 2 plus --solve-queue 3 is more than half of "
                       "--max-threads 8"),
            std::string::npos)
      << error;
}

// A malformed failpoint value stops the start (exit 2) and says what it
// must be.
TEST_F(SolvePoolE2eTest, RefusesAMalformedFailpointValue) {
#ifndef HANDCLASP_TEST_FAILPOINTS
  GTEST_SKIP() << "handclaspd was built without HANDCLASP_TEST_FAILPOINTS";
#endif
  dir_ = testing::MakeTempDir();
  server_ = std::make_unique<ServerProcess>(dir_, dir_ + "/var/handclasp.db");
  server_->set_extra_env({"HANDCLASP_FAILPOINT_SOLVE_DELAY_MS=12x"});
  std::string error;
  EXPECT_FALSE(server_->Start(&error));
  EXPECT_NE(error.find("status 2"), std::string::npos) << error;
  EXPECT_NE(error.find("HANDCLASP_FAILPOINT_SOLVE_DELAY_MS must be a whole number of "
                       "milliseconds"),
            std::string::npos)
      << error;
}

}  // namespace
}  // namespace handclasp
