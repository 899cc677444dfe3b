// Crash safety through the real server: handclaspd on a real SQLite file is
// killed with SIGKILL at random moments while client threads, each with its
// own channel, push points, solve and activate; it is restarted on the same
// file and port every time. Afterwards the store must hold exactly what it
// acknowledged:
//   - points: every acknowledged batch once, with its coordinates and names;
//     a batch whose answer was lost is all there or not at all (and a retry
//     with its request_id then stores it exactly once); point ids gapless;
//   - solves (not idempotent, never retried): every acknowledged one is the
//     stored version it returned, with the same R, t and point set; an
//     unacknowledged one landed whole or not at all; versions gapless 1..N;
//   - activations (not idempotent): every acknowledged one is in the log
//     once; the log is a chain (each event's previous version is the version
//     of the event before it), sequences gapless; states agree with it;
//   - PRAGMA integrity_check says ok.
// On PostgreSQL (the "pg." copy, HANDCLASP_TEST_ENGINE=postgres) two
// handclaspd instances serve one database, the client threads are spread
// over both, each kill takes one of them (the other keeps serving), and once,
// half-way, the PostgreSQL server itself is restarted with
// `pg_ctl restart -m immediate` (a crash of the database: WAL replay); the
// same checks then hold across instances.
// The kill delays and the points come from a seeded RNG; the seed is printed
// (HANDCLASP_CRASH_SEED=N replays the same kill schedule and data; the
// threads' interleaving is the machine's).
#include <google/protobuf/util/time_util.h>
#include <gtest/gtest.h>
#include <openssl/evp.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "core/rotation.h"
#include "tests/e2e/reliability_util.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using testing::ServerProcess;
using Clock = std::chrono::steady_clock;

constexpr const char* kCell = "cells/c1";
constexpr int kKills = 40;
constexpr int kPusherThreads = 4;
constexpr int kPointsPerBatch = 5;
constexpr int kSolveSessions = 3;
constexpr int kPointsPerSolveSession = 12;
// Kill this long (uniform) after every client thread was served again.
constexpr int kMaxKillDelay_ms = 300;
// A client thread not served this long after a restart has not recovered.
constexpr auto kRecoveryTimeout = std::chrono::seconds(15);
constexpr auto kCallTimeout = std::chrono::seconds(3);
constexpr auto kRetryPause = std::chrono::milliseconds(20);

// One attempt per call: the threads repeat failed calls themselves, so every
// failure is seen and counted here (the library would retry UNAVAILABLE
// AddPoints with the same request_id just the same).
std::unique_ptr<Client> LoadClient(const std::string& target, const std::string& actor) {
  client::RetryPolicy once;
  once.max_attempts = 1;
  return testing::MakeQuickReconnectClient(target, actor, kCallTimeout, once);
}

// Ground truth b1_T_b2 of the cell (floor:wall): Rz(30) Ry(90) Rz(-50).
Eigen::Matrix3d TrueRotation() {
  return Rz(DegToRad(30.0)) * Ry(DegToRad(90.0)) * Rz(DegToRad(-50.0));
}
const Eigen::Vector3d kTrueT_mm(1500.0, -200.0, 800.0);

void SetVector(const Eigen::Vector3d& v, v1::Vector3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

// A point in the workspace with its image in b1 plus `noise_mm` (sd) noise.
v1::Point RandomPoint(std::mt19937_64& rng, double noise_mm) {
  std::uniform_real_distribution<double> pos_mm(-800.0, 800.0);
  std::normal_distribution<double> noise(0.0, noise_mm);
  const Eigen::Vector3d b2_p_mm(pos_mm(rng), pos_mm(rng), pos_mm(rng) + 1000.0);
  Eigen::Vector3d b1_p_mm = TrueRotation() * b2_p_mm + kTrueT_mm;
  if (noise_mm > 0) b1_p_mm += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  v1::Point p;
  SetVector(b1_p_mm, p.mutable_b1_p_mm());
  SetVector(b2_p_mm, p.mutable_b2_p_mm());
  return p;
}

bool Transient(handclasp::StatusCode code) {
  return code == handclasp::StatusCode::kUnavailable ||
         code == handclasp::StatusCode::kDeadlineExceeded ||
         code == handclasp::StatusCode::kCancelled;
}

std::string Sha256Hex(const std::string& data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(data.data(), data.size(), digest, &length, EVP_sha256(), nullptr);
  std::string hex;
  char byte[3];
  for (unsigned int i = 0; i < length; ++i) {
    std::snprintf(byte, sizeof byte, "%02x", digest[i]);
    hex += byte;
  }
  return hex;
}

// PointSet.sha256 as the proto defines it.
std::string PointSetSha256(const std::vector<v1::Point>& points) {
  std::string content;
  char number[64];
  for (const v1::Point& p : points) {
    content += p.name() + "\n";
    for (double v : {p.b1_p_mm().x(), p.b1_p_mm().y(), p.b1_p_mm().z(), p.b2_p_mm().x(),
                     p.b2_p_mm().y(), p.b2_p_mm().z()}) {
      std::snprintf(number, sizeof number, "%.17g\n", v);
      content += number;
    }
  }
  return Sha256Hex(content);
}

bool SameVector(const v1::Vector3& a, const v1::Vector3& b) {
  return a.x() == b.x() && a.y() == b.y() && a.z() == b.z();
}

// --- what the client threads did ------------------------------------------------

struct Batch {
  v1::AddPointsRequest request;
  bool acked = false;
  std::vector<std::string> names;  // from the acknowledgement
  int attempts = 0;
  bool replayed = false;  // the acknowledgement said the batch had landed earlier
};

struct SolveAttempt {
  std::string label;  // unique: finds the version it stored, if any
  int session = 0;    // index into the solve sessions
  bool acked = false;
  v1::Calibration response;
};

enum class Outcome { kAcked, kUnknown, kRefused };

struct ActivateAttempt {
  std::string reason;  // unique: finds its event in the log, if any
  int64_t version = 0;
  Outcome outcome = Outcome::kUnknown;
};

// Client threads: pushers 0..3, then the solver, then the activator.
constexpr int kSolverThread = kPusherThreads;
constexpr int kActivatorThread = kPusherThreads + 1;
constexpr int kClientThreads = kPusherThreads + 2;

struct Shared {
  std::atomic<bool> stop{false};
  std::atomic<int> epoch{0};  // restarts so far
  // Per thread: the latest epoch in which a call started and was acknowledged.
  std::array<std::atomic<int>, kClientThreads> served_epoch{};
  std::atomic<int> transient_failures{0};
  std::mutex mu;
  std::vector<int64_t> solved_versions;  // acknowledged, for the activator
  std::vector<std::string> unexpected;   // errors that must not happen

  Shared() {
    for (auto& e : served_epoch) e = -1;  // not served yet
  }
  void Served(int thread, int started_epoch) {
    int seen = served_epoch[thread].load();
    while (seen < started_epoch &&
           !served_epoch[thread].compare_exchange_weak(seen, started_epoch)) {
    }
  }
  std::string UnexpectedText() {
    std::lock_guard<std::mutex> lock(mu);
    std::string text;
    for (const std::string& e : unexpected) text += e + "\n";
    return text;
  }
  void Unexpected(const std::string& what, const handclasp::Status& status) {
    std::lock_guard<std::mutex> lock(mu);
    unexpected.push_back(what + ": code " + std::to_string(static_cast<int>(status.code())) + ": " +
                         status.message());
  }
};

// Stops the client threads and joins them, also when an ASSERT returns
// early (a joinable std::thread aborts the process).
struct JoinGuard {
  Shared* shared;
  std::vector<std::thread>* threads;
  void Join() {
    shared->stop = true;
    for (auto& t : *threads) {
      if (t.joinable()) t.join();
    }
  }
  ~JoinGuard() { Join(); }
};

// Pushes batches until stopped; each batch is repeated with its request_id
// until acknowledged (or the test stops while it is unanswered).
void Pusher(int thread, uint64_t seed, const std::string& target, const std::string& session,
            Shared* shared, std::vector<Batch>* batches) {
  auto client = LoadClient(target, "pusher-" + std::to_string(thread));
  std::mt19937_64 rng(seed + 1000 * static_cast<uint64_t>(thread + 1));
  for (int b = 0; !shared->stop.load(); ++b) {
    Batch batch;
    batch.request.set_parent(session);
    batch.request.set_request_id("p" + std::to_string(thread) + "-" + std::to_string(b));
    for (int i = 0; i < kPointsPerBatch; ++i) *batch.request.add_points() = RandomPoint(rng, 0.0);
    while (true) {
      const int epoch = shared->epoch.load();
      ++batch.attempts;
      auto added = client->AddPoints(batch.request);
      if (added.ok()) {
        batch.acked = true;
        batch.replayed = added->replayed();
        for (const auto& p : added->points()) batch.names.push_back(p.name());
        shared->Served(thread, epoch);
        break;
      }
      if (!Transient(added.status().code())) {
        shared->Unexpected("AddPoints " + batch.request.request_id(), added.status());
        shared->stop = true;
        break;
      }
      ++shared->transient_failures;
      if (shared->stop.load()) break;
      std::this_thread::sleep_for(kRetryPause);
    }
    batches->push_back(std::move(batch));
  }
}

void Solver(uint64_t seed, const std::string& target, const std::vector<std::string>& sessions,
            Shared* shared, std::vector<SolveAttempt>* attempts) {
  auto client = LoadClient(target, "solver");
  const v1::Estimator estimators[] = {v1::OPTIMAL, v1::ROBUST, v1::PAPER};
  std::mt19937_64 rng(seed + 7);
  for (int s = 0; !shared->stop.load(); ++s) {
    SolveAttempt attempt;
    attempt.label = "solve-" + std::to_string(s);
    attempt.session = static_cast<int>(rng() % sessions.size());
    v1::SolveSessionRequest request;
    request.set_name(sessions[attempt.session]);
    request.set_label(attempt.label);
    request.mutable_options()->set_estimator(estimators[s % 3]);
    const int epoch = shared->epoch.load();
    auto solved = client->SolveSession(request);
    if (solved.ok()) {
      attempt.acked = true;
      attempt.response = *solved;
      shared->Served(kSolverThread, epoch);
      std::lock_guard<std::mutex> lock(shared->mu);
      shared->solved_versions.push_back(solved->version());
    } else if (Transient(solved.status().code())) {
      ++shared->transient_failures;
      std::this_thread::sleep_for(kRetryPause);
    } else {
      shared->Unexpected("SolveSession " + attempt.label, solved.status());
      shared->stop = true;
    }
    attempts->push_back(std::move(attempt));
  }
}

void Activator(uint64_t seed, const std::string& target, Shared* shared,
               std::vector<ActivateAttempt>* attempts) {
  auto client = LoadClient(target, "activator");
  std::mt19937_64 rng(seed + 11);
  for (int a = 0; !shared->stop.load();) {
    int64_t version = 0;
    {
      std::lock_guard<std::mutex> lock(shared->mu);
      if (!shared->solved_versions.empty()) {
        version = shared->solved_versions[rng() % shared->solved_versions.size()];
      }
    }
    if (version == 0) {
      std::this_thread::sleep_for(kRetryPause);
      continue;
    }
    ActivateAttempt attempt;
    attempt.reason = "activate-" + std::to_string(a++);
    attempt.version = version;
    const int epoch = shared->epoch.load();
    auto activated = client->ActivateCalibration(
        std::string(kCell) + "/calibrations/" + std::to_string(version), attempt.reason);
    if (activated.ok()) {
      attempt.outcome = Outcome::kAcked;
      if (activated->version() != version || activated->state() != v1::ACTIVE) {
        shared->Unexpected("ActivateCalibration " + attempt.reason + " answered version " +
                               std::to_string(activated->version()) + " state " +
                               std::to_string(activated->state()),
                           handclasp::OkStatus());
      }
      shared->Served(kActivatorThread, epoch);
    } else if (activated.status().code() == handclasp::StatusCode::kAlreadyExists) {
      attempt.outcome = Outcome::kRefused;  // already the active one: nothing written
      shared->Served(kActivatorThread, epoch);
    } else if (Transient(activated.status().code())) {
      ++shared->transient_failures;
      std::this_thread::sleep_for(kRetryPause);
    } else {
      shared->Unexpected("ActivateCalibration " + attempt.reason, activated.status());
      shared->stop = true;
    }
    attempts->push_back(std::move(attempt));
  }
}

uint64_t TestSeed() {
  if (const char* env = std::getenv("HANDCLASP_CRASH_SEED")) return std::strtoull(env, nullptr, 10);
  return std::random_device{}();
}

// `pg_ctl restart -m immediate` of the test cluster (deploy/pg-cluster.sh):
// the database crashes and recovers from its WAL. "" or what went wrong.
std::string RestartPostgresImmediately() {
  const char* dir = std::getenv("HANDCLASP_TEST_PG_DIR");
  const char* bin = std::getenv("HANDCLASP_TEST_PG_BIN");
  if (dir == nullptr || bin == nullptr) return "HANDCLASP_TEST_PG_DIR/BIN are not set";
  const std::string pg_ctl = std::string(bin) + "/pg_ctl -D " + dir + "/data -l " + dir +
                             "/server.log -m immediate -w -t 60 restart >/dev/null";
  const std::string command = (geteuid() == 0 ? "runuser -u postgres -- " : "") + pg_ctl;
  return std::system(command.c_str()) == 0 ? "" : "failed: " + command;
}

class CrashE2e : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    db_path_ = dir_ + "/var/handclasp.db";
    // Several instances share a PostgreSQL database; SQLite is one process's.
    const int instances = testing::TestEngineIsPostgres() ? 2 : 1;
    for (int i = 0; i < instances; ++i) {
      servers_.push_back(std::make_unique<ServerProcess>(dir_, db_path_));
      std::string error;
      ASSERT_TRUE(servers_.back()->Start(&error)) << error;
      ASSERT_TRUE(servers_.back()->WaitServing()) << servers_.back()->stderr_text();
      targets_.push_back(servers_.back()->target());
    }
    server_ = servers_.front().get();
    target_ = targets_.front();
  }
  void TearDown() override {
    servers_.clear();  // SIGKILLs the servers still running
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  // A client for setup and checks, with the library's ordinary channel.
  std::unique_ptr<Client> CheckClient() {
    client::ConnectionOptions options;
    options.target = target_;
    options.timeout = std::chrono::seconds(30);
    options.actor = "crash-check";
    return std::make_unique<Client>(options);
  }

  std::string dir_;
  std::string db_path_;
  std::vector<std::unique_ptr<ServerProcess>> servers_;
  std::vector<std::string> targets_;  // of servers_, in order
  ServerProcess* server_ = nullptr;   // the first instance
  std::string target_;                // its address
};

TEST_F(CrashE2e, KilledServerKeepsExactlyWhatItAcknowledged) {
  const uint64_t seed = TestSeed();
  std::cout << "crash test seed " << seed << " (HANDCLASP_CRASH_SEED=" << seed << " replays it)"
            << std::endl;
  RecordProperty("seed", std::to_string(seed));
  const auto start_time = Clock::now();

  // --- setup: the cell, a session for the pushers, sessions to solve.
  auto setup = CheckClient();
  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  ASSERT_TRUE(setup->CreateCell("c1", cell).ok());
  auto push_session = setup->CreateSession(kCell, v1::Session());
  ASSERT_TRUE(push_session.ok()) << push_session.status().message();
  std::vector<std::string> solve_sessions;
  std::vector<std::string> solve_hashes;  // expected PointSet.sha256 per session
  std::vector<std::vector<std::string>> solve_point_names;
  std::mt19937_64 setup_rng(seed);
  for (int s = 0; s < kSolveSessions; ++s) {
    auto session = setup->CreateSession(kCell, v1::Session());
    ASSERT_TRUE(session.ok()) << session.status().message();
    v1::AddPointsRequest request;
    request.set_parent(session->name());
    request.set_request_id("solve-points-" + std::to_string(s));
    for (int i = 0; i < kPointsPerSolveSession; ++i) {
      *request.add_points() = RandomPoint(setup_rng, 0.05);
    }
    auto added = setup->AddPoints(request);
    ASSERT_TRUE(added.ok()) << added.status().message();
    std::vector<v1::Point> points(added->points().begin(), added->points().end());
    std::vector<std::string> names;
    names.reserve(points.size());
    for (const auto& p : points) names.push_back(p.name());
    solve_sessions.push_back(session->name());
    solve_hashes.push_back(PointSetSha256(points));
    solve_point_names.push_back(names);
  }
  setup.reset();

  // --- load and kills.
  Shared shared;
  std::vector<std::vector<Batch>> batches(kPusherThreads);
  std::vector<SolveAttempt> solves;
  std::vector<ActivateAttempt> activations;
  std::vector<std::thread> threads;
  threads.reserve(kPusherThreads);
  // Thread t talks to instance t mod n: writes of one kind reach every
  // instance, so numbering and exactly-once are shared through the database.
  auto target_of = [&](int thread) { return targets_[thread % targets_.size()]; };
  for (int t = 0; t < kPusherThreads; ++t) {
    threads.emplace_back(Pusher, t, seed, target_of(t), push_session->name(), &shared, &batches[t]);
  }
  threads.emplace_back(Solver, seed, target_of(kSolverThread), solve_sessions, &shared, &solves);
  threads.emplace_back(Activator, seed, target_of(kActivatorThread), &shared, &activations);
  JoinGuard join_guard{&shared, &threads};

  std::mt19937_64 kill_rng(seed + 3);
  std::uniform_int_distribution<int> kill_delay_ms(0, kMaxKillDelay_ms);
  double restart_ms_max = 0, recovery_ms_max = 0, restart_ms_sum = 0, recovery_ms_sum = 0;
  auto restarted_at = Clock::now();
  for (int kill = 1; kill <= kKills; ++kill) {
    const auto recovery_deadline = Clock::now() + kRecoveryTimeout;
    for (int t = 0; t < kClientThreads; ++t) {
      while (shared.served_epoch[t].load() < shared.epoch.load() && !shared.stop.load()) {
        ASSERT_LT(Clock::now(), recovery_deadline)
            << "client thread " << t << " was not served within " << kRecoveryTimeout.count()
            << " s after restart " << shared.epoch.load();
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
    }
    ASSERT_FALSE(shared.stop.load()) << "a client thread stopped: " << shared.UnexpectedText();
    const double recovery_ms =
        std::chrono::duration<double, std::milli>(Clock::now() - restarted_at).count();
    recovery_ms_sum += recovery_ms;
    recovery_ms_max = std::max(recovery_ms_max, recovery_ms);
    std::this_thread::sleep_for(std::chrono::milliseconds(kill_delay_ms(kill_rng)));
    ServerProcess& victim = *servers_[kill_rng() % servers_.size()];
    const std::string victim_target = victim.target();
    victim.Kill9();
    if (kill == kKills) break;
    const auto killed_at = Clock::now();
    if (testing::TestEngineIsPostgres() && kill == kKills / 2) {
      // The database crashes too while the other instance is under load.
      const std::string restarted = RestartPostgresImmediately();
      ASSERT_EQ(restarted, "");
    }
    std::string error;
    ASSERT_TRUE(victim.Restart(&error)) << "restart " << kill << ": " << error;
    ASSERT_EQ(victim.target(), victim_target);
    ASSERT_TRUE(victim.WaitServing()) << victim.stderr_text();
    restarted_at = Clock::now();
    const double restart_ms =
        std::chrono::duration<double, std::milli>(restarted_at - killed_at).count();
    restart_ms_sum += restart_ms;
    restart_ms_max = std::max(restart_ms_max, restart_ms);
    ++shared.epoch;
  }
  join_guard.Join();
  const double load_s = std::chrono::duration<double>(Clock::now() - start_time).count();
  for (const std::string& e : shared.unexpected) ADD_FAILURE() << "unexpected error: " << e;

  // --- the store after the last kill, through a cleanly restarted server.
  for (auto& server : servers_) server->Kill9();
  {
    std::string error;
    ASSERT_TRUE(server_->Restart(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
  }
  auto check = CheckClient();

  // Points: exactly once per acknowledged batch, whole or nothing otherwise.
  std::vector<v1::Point> stored;
  ASSERT_TRUE(testing::ListAllPoints(*check, push_session->name(), &stored).ok());
  std::map<std::string, std::vector<const v1::Point*>> stored_by_request;
  for (size_t i = 0; i < stored.size(); ++i) {
    ASSERT_EQ(stored[i].name(), push_session->name() + "/points/" + std::to_string(i + 1))
        << "point ids are not gapless";
    stored_by_request[stored[i].request_id()].push_back(&stored[i]);
  }
  std::map<std::string, const Batch*> batch_by_request;
  for (const auto& per_thread : batches) {
    for (const Batch& b : per_thread) batch_by_request[b.request.request_id()] = &b;
  }
  for (const auto& [request_id, points] : stored_by_request) {
    EXPECT_EQ(batch_by_request.count(request_id), 1u)
        << points.size() << " stored points of unknown request " << request_id;
  }
  int acked_batches = 0, lost_answer_present = 0, lost_answer_absent = 0, retried_batches = 0;
  std::vector<const Batch*> unacked;
  for (const auto& [request_id, batch] : batch_by_request) {
    const auto it = stored_by_request.find(request_id);
    const size_t count = it == stored_by_request.end() ? 0 : it->second.size();
    if (batch->attempts > 1) ++retried_batches;
    if (batch->acked) {
      ++acked_batches;
      ASSERT_EQ(count, static_cast<size_t>(kPointsPerBatch)) << "acknowledged " << request_id;
      for (int i = 0; i < kPointsPerBatch; ++i) {
        EXPECT_EQ(it->second[i]->name(), batch->names[i]) << request_id;
      }
    } else {
      unacked.push_back(batch);
      ASSERT_TRUE(count == 0 || count == static_cast<size_t>(kPointsPerBatch))
          << "unacknowledged " << request_id << " is partly stored: " << count << " points";
      ++(count == 0 ? lost_answer_absent : lost_answer_present);
    }
    for (size_t i = 0; i < count; ++i) {
      EXPECT_TRUE(SameVector(it->second[i]->b1_p_mm(), batch->request.points(i).b1_p_mm()) &&
                  SameVector(it->second[i]->b2_p_mm(), batch->request.points(i).b2_p_mm()))
          << request_id << " point " << i << " has other coordinates than were sent";
    }
  }
  // The batches left unanswered by the last kill, sent again with their ids:
  // stored exactly once, and "replayed" exactly when they had landed.
  int64_t expected_points = static_cast<int64_t>(stored.size());
  for (const Batch* batch : unacked) {
    auto again = check->AddPoints(batch->request);
    ASSERT_TRUE(again.ok()) << again.status().message();
    const bool landed = stored_by_request.count(batch->request.request_id()) > 0;
    EXPECT_EQ(again->replayed(), landed) << batch->request.request_id();
    if (!landed) expected_points += kPointsPerBatch;
  }
  {
    auto session = check->GetSession(push_session->name());
    ASSERT_TRUE(session.ok());
    EXPECT_EQ(session->point_count(), expected_points);
  }

  // Calibrations: versions 1..N; each acknowledged solve is the version it
  // returned, unchanged; each stored version comes from one solve attempt.
  std::vector<v1::Calibration> calibrations;
  ASSERT_TRUE(testing::ListAllCalibrations(*check, kCell, &calibrations).ok());
  std::map<int64_t, const v1::Calibration*> by_version;
  std::map<std::string, const v1::Calibration*> by_label;
  for (const v1::Calibration& c : calibrations) {
    EXPECT_TRUE(by_version.emplace(c.version(), &c).second) << "version twice: " << c.version();
    EXPECT_TRUE(by_label.emplace(c.label(), &c).second) << "one solve stored twice: " << c.label();
  }
  ASSERT_FALSE(by_version.empty());
  EXPECT_EQ(by_version.begin()->first, 1);
  EXPECT_EQ(by_version.rbegin()->first, static_cast<int64_t>(by_version.size()))
      << "calibration versions are not gapless";
  std::map<std::string, const SolveAttempt*> solve_by_label;
  for (const SolveAttempt& s : solves) solve_by_label[s.label] = &s;
  int solves_acked = 0, solves_lost_present = 0, solves_lost_absent = 0;
  for (const v1::Calibration& c : calibrations) {
    const auto it = solve_by_label.find(c.label());
    ASSERT_NE(it, solve_by_label.end()) << c.name() << " has an unknown label " << c.label();
    const int s = it->second->session;
    EXPECT_EQ(c.session(), solve_sessions[s]) << c.name();
    EXPECT_EQ(c.point_set().sha256(), solve_hashes[s]) << c.name();
    EXPECT_EQ(
        std::vector<std::string>(c.point_set().points().begin(), c.point_set().points().end()),
        solve_point_names[s])
        << c.name();
    EXPECT_EQ(c.residuals_size(), kPointsPerSolveSession) << c.name();
  }
  for (const SolveAttempt& s : solves) {
    const auto it = by_label.find(s.label);
    if (!s.acked) {
      ++(it == by_label.end() ? solves_lost_absent : solves_lost_present);
      continue;
    }
    ++solves_acked;
    ASSERT_NE(it, by_label.end()) << "acknowledged solve " << s.label << " (version "
                                  << s.response.version() << ") is not stored";
    const v1::Calibration& c = *it->second;
    EXPECT_EQ(c.version(), s.response.version()) << s.label;
    EXPECT_EQ(c.name(), s.response.name()) << s.label;
    ASSERT_EQ(c.b1_r_b2().matrix_row_major_size(), 9) << s.label;
    for (int i = 0; i < 9; ++i) {
      EXPECT_EQ(c.b1_r_b2().matrix_row_major(i), s.response.b1_r_b2().matrix_row_major(i))
          << s.label << " R[" << i << "]";
    }
    EXPECT_TRUE(SameVector(c.b1_t_b2_mm(), s.response.b1_t_b2_mm())) << s.label;
    EXPECT_EQ(c.point_set().sha256(), s.response.point_set().sha256()) << s.label;
    EXPECT_EQ(c.estimator(), s.response.estimator()) << s.label;
    EXPECT_EQ(c.rss_mm2(), s.response.rss_mm2()) << s.label;
  }

  // Activations: end the log with a sentinel activation, then read it whole.
  auto active = check->GetCalibration(std::string(kCell) + "/calibrations/active");
  int64_t sentinel_version = 1;
  if (active.ok() && active->version() == 1) sentinel_version = 2;
  ASSERT_TRUE(
      check
          ->ActivateCalibration(
              std::string(kCell) + "/calibrations/" + std::to_string(sentinel_version), "sentinel")
          .ok());
  std::vector<v1::ActivationEvent> events;
  {
    v1::WatchCalibrationsRequest request;
    request.set_parent(kCell);
    request.set_after_sequence(0);
    auto watch = check->WatchCalibrations(request, std::chrono::seconds(30));
    v1::ActivationEvent event;
    while (watch->Next(&event)) {
      events.push_back(event);
      if (event.reason() == "sentinel") break;
    }
    watch->Cancel();
  }
  ASSERT_FALSE(events.empty());
  ASSERT_EQ(events.back().reason(), "sentinel") << "the log did not replay up to the sentinel";
  std::map<std::string, const v1::ActivationEvent*> event_by_reason;
  for (size_t i = 0; i < events.size(); ++i) {
    const v1::ActivationEvent& e = events[i];
    EXPECT_EQ(e.sequence(), static_cast<int64_t>(i + 1)) << "activation sequence not gapless";
    EXPECT_EQ(e.previous_version(), i == 0 ? 0 : events[i - 1].version())
        << "event " << e.sequence() << " does not chain to the one before";
    if (i > 0) {
      EXPECT_GE(
          google::protobuf::util::TimeUtil::TimestampToMicroseconds(e.event_time()),
          google::protobuf::util::TimeUtil::TimestampToMicroseconds(events[i - 1].event_time()))
          << "event " << e.sequence() << " is older than the one before";
    }
    EXPECT_NE(e.version(), e.previous_version()) << "event " << e.sequence();
    EXPECT_EQ(by_version.count(e.version()), 1u) << "event of a missing version " << e.version();
    EXPECT_TRUE(event_by_reason.emplace(e.reason(), &e).second)
        << "one activation logged twice: " << e.reason();
  }
  std::set<std::string> attempted_reasons = {"sentinel"};
  int activations_acked = 0, activations_refused = 0, activations_lost_present = 0,
      activations_lost_absent = 0;
  for (const ActivateAttempt& a : activations) {
    attempted_reasons.insert(a.reason);
    const auto it = event_by_reason.find(a.reason);
    if (it != event_by_reason.end()) {
      EXPECT_EQ(it->second->version(), a.version) << a.reason;
    }
    switch (a.outcome) {
      case Outcome::kAcked:
        ++activations_acked;
        EXPECT_NE(it, event_by_reason.end()) << "acknowledged " << a.reason << " is not logged";
        break;
      case Outcome::kRefused:
        ++activations_refused;
        EXPECT_EQ(it, event_by_reason.end()) << "refused " << a.reason << " is logged";
        break;
      case Outcome::kUnknown:
        ++(it == event_by_reason.end() ? activations_lost_absent : activations_lost_present);
        break;
    }
  }
  for (const auto& e : events) {
    EXPECT_EQ(attempted_reasons.count(e.reason()), 1u) << "unknown activation " << e.reason();
  }
  // States are derived from the log: the last event's version is ACTIVE,
  // others ever activated SUPERSEDED, the rest CANDIDATE.
  ASSERT_TRUE(testing::ListAllCalibrations(*check, kCell, &calibrations).ok());
  std::set<int64_t> ever_active;
  for (const auto& e : events) ever_active.insert(e.version());
  for (const v1::Calibration& c : calibrations) {
    const v1::CalibrationState want = c.version() == sentinel_version  ? v1::ACTIVE
                                      : ever_active.count(c.version()) ? v1::SUPERSEDED
                                                                       : v1::CANDIDATE;
    EXPECT_EQ(c.state(), want) << c.name();
  }

  // The audit log was written in the same transactions: one event per stored
  // batch, calibration and activation, never one for a change that is absent.
  {
    std::vector<v1::Point> final_points;
    ASSERT_TRUE(testing::ListAllPoints(*check, push_session->name(), &final_points).ok());
    std::set<std::string> final_requests;
    for (const auto& p : final_points) final_requests.insert(p.request_id());
    std::map<std::string, int> by_action;
    std::set<std::string> audited_requests;
    v1::ListAuditEventsRequest request;
    request.set_parent(kCell);
    request.set_page_size(1000);
    do {
      auto page = check->ListAuditEvents(request);
      ASSERT_TRUE(page.ok()) << page.status().message();
      for (const auto& e : page->events()) {
        ++by_action[e.action()];
        if (e.action() == "AddPoints" && e.resource() == push_session->name()) {
          auto details = nlohmann::json::parse(e.details_json());
          EXPECT_TRUE(audited_requests.insert(details["request_id"].get<std::string>()).second)
              << "one batch audited twice: " << e.details_json();
        }
      }
      request.set_page_token(page->next_page_token());
    } while (!request.page_token().empty());
    EXPECT_EQ(audited_requests, final_requests);
    EXPECT_EQ(by_action["CreateCalibration"], static_cast<int>(calibrations.size()));
    EXPECT_EQ(by_action["ActivateCalibration"], static_cast<int>(events.size()));
  }

  // --- the file itself, after a clean stop.
  check.reset();
  ASSERT_EQ(server_->Terminate(), 0) << server_->stderr_text();
  EXPECT_EQ(testing::StoreFileProblems(db_path_), "");

  const double total_s = std::chrono::duration<double>(Clock::now() - start_time).count();
  std::printf(
      "crash test: %d kills in %.1f s (total %.1f s); points: %d batches of %d acknowledged, "
      "%d retried, %zu unanswered at the last kill (%d had landed, %d had not), %zu points "
      "stored; solves: %d acknowledged, %d unanswered (%d landed); activations: %d "
      "acknowledged, %d refused as already active, %d unanswered (%d landed), %zu events; "
      "%d transient failures seen by clients; restart to SERVING %.0f ms mean, %.0f ms max; "
      "every client served again %.0f ms mean, %.0f ms max after that\n",
      kKills, load_s, total_s, acked_batches, kPointsPerBatch, retried_batches, unacked.size(),
      lost_answer_present, lost_answer_absent, stored.size(), solves_acked,
      solves_lost_present + solves_lost_absent, solves_lost_present, activations_acked,
      activations_refused, activations_lost_present + activations_lost_absent,
      activations_lost_present, events.size(), shared.transient_failures.load(),
      restart_ms_sum / (kKills - 1), restart_ms_max, recovery_ms_sum / kKills, recovery_ms_max);
  RecordProperty("kills", kKills);
  RecordProperty("acknowledged_batches", acked_batches);
  RecordProperty("acknowledged_solves", solves_acked);
  RecordProperty("acknowledged_activations", activations_acked);
}

// The lost-answer case on purpose. A SIGKILL at a random moment rarely falls
// between a COMMIT and its answer, so the test above may pass without ever
// retrying a batch that had landed. Here the test-only failpoint
// HANDCLASP_FAILPOINT_EXIT_AFTER_ADD_POINTS (server/failpoints.h) ends
// handclaspd right after every kExitEvery-th committed AddPoints, before the
// answer; the pushers retry with the same request_id on the restarted
// server. Required: every exit was the failpoint's, at least one
// acknowledgement per exit was a replay (a retry of a batch whose first
// answer was lost), and every batch is stored exactly once.
TEST_F(CrashE2e, AnswersLostAfterTheCommitAreRetriedAndLandExactlyOnce) {
#ifndef HANDCLASP_TEST_FAILPOINTS
  GTEST_FAIL() << "handclaspd and this test must be built with -DHANDCLASP_TEST_FAILPOINTS=ON";
#else
  constexpr int kExits = 12;
  constexpr int kExitEvery = 9;
  constexpr int kPushers = 3;
  auto setup = CheckClient();
  v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  ASSERT_TRUE(setup->CreateCell("c1", cell).ok());
  auto session = setup->CreateSession(kCell, v1::Session());
  ASSERT_TRUE(session.ok()) << session.status().message();
  setup.reset();
  server_->Kill9();
  server_->set_extra_env(
      {"HANDCLASP_FAILPOINT_EXIT_AFTER_ADD_POINTS=" + std::to_string(kExitEvery)});
  std::string error;
  ASSERT_TRUE(server_->Restart(&error)) << error;
  ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();

  const uint64_t seed = TestSeed();
  Shared shared;
  std::vector<std::vector<Batch>> batches(kPushers);
  std::vector<std::thread> threads;
  threads.reserve(kPushers);
  for (int t = 0; t < kPushers; ++t) {
    threads.emplace_back(Pusher, t, seed, target_, session->name(), &shared, &batches[t]);
  }
  JoinGuard join_guard{&shared, &threads};
  for (int exit = 1; exit <= kExits; ++exit) {
    const int status = server_->WaitExit(std::chrono::seconds(30));
    ASSERT_EQ(status, 86) << "exit " << exit << ": handclaspd did not stop at the failpoint\n"
                          << shared.UnexpectedText() << server_->stderr_text();
    // No WaitServing here: the pushers' retries are waiting for the port,
    // and a fast host commits the next kExitEvery batches and exits again
    // before a health check gets an answer. The next WaitExit's status 86
    // proves the restarted server served them.
    ASSERT_TRUE(server_->Restart(&error)) << "restart " << exit << ": " << error;
  }
  // Let the retries of the last exit be answered, then stop before the next.
  server_->Kill9();
  server_->set_extra_env({});
  ASSERT_TRUE(server_->Restart(&error)) << error;
  ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  join_guard.Join();
  for (const std::string& e : shared.unexpected) ADD_FAILURE() << "unexpected error: " << e;

  auto check = CheckClient();
  std::vector<v1::Point> stored;
  ASSERT_TRUE(testing::ListAllPoints(*check, session->name(), &stored).ok());
  std::map<std::string, int> stored_per_request;
  for (size_t i = 0; i < stored.size(); ++i) {
    ASSERT_EQ(stored[i].name(), session->name() + "/points/" + std::to_string(i + 1))
        << "point ids are not gapless";
    ++stored_per_request[stored[i].request_id()];
  }
  int acked = 0, replays = 0, unacked = 0, unacked_present = 0;
  for (const auto& per_thread : batches) {
    for (const Batch& b : per_thread) {
      const int count = stored_per_request[b.request.request_id()];
      if (b.acked) {
        ++acked;
        if (b.replayed) ++replays;
        EXPECT_EQ(count, kPointsPerBatch)
            << b.request.request_id() << " (acknowledged" << (b.replayed ? " as a replay)" : ")");
      } else {
        ++unacked;
        EXPECT_TRUE(count == 0 || count == kPointsPerBatch)
            << b.request.request_id() << " is partly stored: " << count << " points";
        if (count > 0) ++unacked_present;
      }
    }
  }
  // Each exit lost at least the answer of the call that reached the
  // failpoint, whose retry is then a replay.
  EXPECT_GE(replays, kExits) << "the lost-answer case was not exercised";
  std::printf(
      "lost-answer test: %d failpoint exits (every %d committed AddPoints), %d batches "
      "acknowledged, %d of them as replays of a batch whose first answer was lost, %d "
      "unanswered at the end (%d had landed), %zu points stored\n",
      kExits, kExitEvery, acked, replays, unacked, unacked_present, stored.size());
  RecordProperty("replays", replays);
#endif
}

}  // namespace
}  // namespace handclasp
