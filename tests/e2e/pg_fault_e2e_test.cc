// Network faults between handclaspd and PostgreSQL, on loopback: the real
// handclaspd reaches the test cluster through a fault-injecting TCP proxy
// (fault_proxy.h) while client threads push points with request ids. The
// proxy delays every packet, drops every connection, stalls (a connection
// that stops answering, also mid-COMMIT), and refuses new connections (the
// database is gone). Throughout:
//   - no call outlives its deadline (plus scheduling slack);
//   - while the database cannot be reached the health service says
//     NOT_SERVING, and SERVING again once it can, without a restart;
//   - afterwards every acknowledged batch is stored exactly once, a batch
//     whose answer was an error is whole or absent (its retry with the same
//     request_id lands once), and point ids are gapless.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/e2e/fault_proxy.h"
#include "tests/e2e/reliability_util.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using testing::FaultProxy;
using testing::ServerProcess;
using Clock = std::chrono::steady_clock;

constexpr int kPushers = 4;
constexpr int kPointsPerBatch = 3;
constexpr auto kCallTimeout = std::chrono::milliseconds(2000);
// handclaspd --db-timeout-ms: a statement (or a stalled connection) is given
// up after this.
constexpr int kDbTimeout_ms = 1000;
// A call may end this much after its deadline (thread scheduling on a
// loaded 2-core machine), not more.
constexpr auto kDeadlineSlack = std::chrono::milliseconds(750);

int PortOf(const std::string& uri) {
  const size_t at = uri.find('@');
  const size_t colon = uri.find(':', at == std::string::npos ? 0 : at);
  return colon == std::string::npos ? 0 : std::atoi(uri.c_str() + colon + 1);
}

std::string WithPort(const std::string& uri, int port) {
  const size_t at = uri.find('@');
  const size_t colon = uri.find(':', at);
  const size_t slash = uri.find('/', colon);
  return uri.substr(0, colon + 1) + std::to_string(port) + uri.substr(slash);
}

// The standard health service's answer for the whole server, or UNKNOWN.
grpc::health::v1::HealthCheckResponse::ServingStatus Health(const std::string& target) {
  auto channel = grpc::CreateChannel(target, grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  if (!stub->Check(&context, request, &response).ok()) {
    return grpc::health::v1::HealthCheckResponse::UNKNOWN;
  }
  return response.status();
}

bool WaitHealth(const std::string& target,
                grpc::health::v1::HealthCheckResponse::ServingStatus want,
                std::chrono::seconds timeout) {
  const auto end = Clock::now() + timeout;
  while (Clock::now() < end) {
    if (Health(target) == want) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

struct Batch {
  v1::AddPointsRequest request;
  bool acked = false;
  std::vector<std::string> names;
};

struct Shared {
  std::atomic<bool> stop{false};
  std::atomic<int64_t> calls{0};
  std::atomic<int64_t> transient{0};
  std::atomic<int64_t> unavailable{0};  // answered UNAVAILABLE (not the client's deadline)
  std::atomic<int64_t> longest_call_ms{0};
  std::mutex mu;
  std::vector<std::string> unexpected;
};

bool Transient(StatusCode code) {
  return code == StatusCode::kUnavailable || code == StatusCode::kDeadlineExceeded;
}

void Pusher(int thread, const std::string& target, const std::string& session, Shared* shared,
            std::vector<Batch>* batches) {
  client::RetryPolicy once;
  once.max_attempts = 1;  // this loop retries, with the same request_id
  auto client = testing::MakeQuickReconnectClient(target, "pusher", kCallTimeout, once);
  for (int b = 0; !shared->stop.load(); ++b) {
    Batch batch;
    batch.request.set_parent(session);
    batch.request.set_request_id("f" + std::to_string(thread) + "-" + std::to_string(b));
    for (int i = 0; i < kPointsPerBatch; ++i) {
      v1::Point* p = batch.request.add_points();
      const double v_mm = thread * 1000.0 + b + i * 0.25;
      p->mutable_b1_p_mm()->set_x(v_mm);
      p->mutable_b1_p_mm()->set_y(1.0);
      p->mutable_b1_p_mm()->set_z(2.0);
      p->mutable_b2_p_mm()->set_x(-v_mm);
      p->mutable_b2_p_mm()->set_y(3.0);
      p->mutable_b2_p_mm()->set_z(4.0);
    }
    while (true) {
      const auto start = Clock::now();
      auto added = client->AddPoints(batch.request);
      const int64_t took_ms =
          std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - start).count();
      ++shared->calls;
      int64_t longest = shared->longest_call_ms.load();
      while (took_ms > longest &&
             !shared->longest_call_ms.compare_exchange_weak(longest, took_ms)) {
      }
      if (added.ok()) {
        batch.acked = true;
        for (const auto& p : added->points()) batch.names.push_back(p.name());
        break;
      }
      if (!Transient(added.status().code())) {
        std::lock_guard<std::mutex> lock(shared->mu);
        shared->unexpected.push_back(batch.request.request_id() + ": code " +
                                     std::to_string(static_cast<int>(added.status().code())) +
                                     ": " + added.status().message());
        break;
      }
      ++shared->transient;
      if (added.status().code() == StatusCode::kUnavailable) ++shared->unavailable;
      if (shared->stop.load()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    batches->push_back(std::move(batch));
  }
}

// handclaspd on a fresh database of the test cluster, reached through a
// FaultProxy, with one cell and an open session; the tests below start it.
class PgFaultE2e : public ::testing::Test {
 protected:
  void SetUp() override {
    if (std::getenv("HANDCLASP_TEST_PG_URI") == nullptr) {
      GTEST_SKIP() << "no PostgreSQL test cluster (deploy/pg-cluster.sh start DIR; . DIR/env)";
    }
  }
  void TearDown() override {
    server_.reset();  // before the proxy it talks through
    proxy_.reset();
    if (!dir_.empty()) testing::RemoveDir(dir_);
  }

  void StartThroughProxy(const std::string& database_key, const std::string& cell_id) {
    const char* pg_dir = std::getenv("HANDCLASP_TEST_PG_DIR");
    ASSERT_NE(pg_dir, nullptr) << "HANDCLASP_TEST_PG_DIR (deploy/pg-cluster.sh's env) is not set";
    const std::string database = testing::PostgresDatabaseFor(database_key);
    ASSERT_FALSE(database.empty());
    proxy_ = std::make_unique<FaultProxy>(PortOf(database));
    ASSERT_TRUE(proxy_->ok());
    dir_ = testing::MakeTempDir();
    server_ = std::make_unique<ServerProcess>(dir_, WithPort(database, proxy_->port()));
    // Through the proxy the address differs from PGPASSFILE's entry: the
    // password comes from the file an operator would give.
    server_->set_extra_args({"--db-password-file", std::string(pg_dir) + "/password",
                             "--db-timeout-ms", std::to_string(kDbTimeout_ms)});
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
    target_ = server_->target();
    setup_ = testing::MakeQuickReconnectClient(target_, "setup", std::chrono::seconds(10));
    v1::Cell cell;
    cell.mutable_robot1()->set_mount("floor");
    cell.mutable_robot2()->set_mount("floor");
    ASSERT_TRUE(setup_->CreateCell(cell_id, cell).ok());
    auto session = setup_->CreateSession("cells/" + cell_id, v1::Session());
    ASSERT_TRUE(session.ok()) << session.status().message();
    session_ = session->name();
  }

  std::unique_ptr<FaultProxy> proxy_;
  std::unique_ptr<ServerProcess> server_;
  std::string dir_;
  std::string target_;
  std::string session_;                    // cells/CELL/sessions/1
  std::unique_ptr<client::Client> setup_;  // default retries, 10 s deadline
};

TEST_F(PgFaultE2e, FaultsOnTheDatabaseLinkLoseNothingAndHangNoCall) {
  ASSERT_NO_FATAL_FAILURE(StartThroughProxy("pg-fault", "f1"));
  FaultProxy& proxy = *proxy_;
  ServerProcess& server = *server_;
  const std::string& target = target_;

  Shared shared;
  std::vector<std::vector<Batch>> batches(kPushers);
  std::vector<std::thread> threads;
  threads.reserve(kPushers);
  for (int t = 0; t < kPushers; ++t) {
    threads.emplace_back(Pusher, t, target, session_, &shared, &batches[t]);
  }
  struct Joiner {
    Shared* shared;
    std::vector<std::thread>* threads;
    ~Joiner() {
      shared->stop = true;
      for (auto& t : *threads) {
        if (t.joinable()) t.join();
      }
    }
  } joiner{&shared, &threads};
  auto phase = [](int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); };

  phase(1000);             // normal
  proxy.set_delay_ms(40);  // a slow link
  phase(1500);
  proxy.set_delay_ms(0);
  proxy.DropAll();  // every connection lost at once
  phase(1000);
  const int64_t transient_before_stall = shared.transient.load();
  const int64_t unavailable_before_stall = shared.unavailable.load();
  const auto stall_start = Clock::now();
  proxy.set_stalled(true);  // the database stops answering, mid-statement
  // The pool's watchdog cuts the stalled connections after the statement
  // timeout: the server answers UNAVAILABLE by itself and its health check
  // (a Ping that would otherwise hang) turns NOT_SERVING.
  const bool stall_not_serving = WaitHealth(
      target, grpc::health::v1::HealthCheckResponse::NOT_SERVING, std::chrono::seconds(6));
  std::this_thread::sleep_until(stall_start + std::chrono::seconds(3));
  const int64_t transient_during_stall = shared.transient.load() - transient_before_stall;
  const int64_t unavailable_during_stall = shared.unavailable.load() - unavailable_before_stall;
  proxy.set_stalled(false);
  proxy.DropAll();
  phase(1000);
  // The database gone: refused connections and the open ones cut.
  proxy.refuse(true);
  proxy.DropAll();
  const bool went_not_serving = WaitHealth(
      target, grpc::health::v1::HealthCheckResponse::NOT_SERVING, std::chrono::seconds(10));
  proxy.refuse(false);
  const bool came_back =
      WaitHealth(target, grpc::health::v1::HealthCheckResponse::SERVING, std::chrono::seconds(15));
  phase(1000);  // normal again
  shared.stop = true;
  for (auto& t : threads) t.join();

  {
    std::lock_guard<std::mutex> lock(shared.mu);
    for (const std::string& e : shared.unexpected) ADD_FAILURE() << "unexpected error: " << e;
  }
  EXPECT_TRUE(went_not_serving) << "health stayed SERVING while the database was unreachable";
  EXPECT_TRUE(came_back) << "health did not return to SERVING: " << server.stderr_text();
  EXPECT_GT(transient_during_stall, 0) << "the stall was not felt: the test would prove nothing";
  EXPECT_TRUE(stall_not_serving) << "health stayed SERVING while the database did not answer";
  EXPECT_GT(unavailable_during_stall, 0)
      << "no call was answered during the stall: every one waited for the client's deadline";
  const auto longest = std::chrono::milliseconds(shared.longest_call_ms.load());
  EXPECT_LE(longest, kCallTimeout + kDeadlineSlack) << "a call outlived its deadline";

  // Every batch, acknowledged or not, is retried once more now (same
  // request_id): an acknowledged one must replay with its ids, an
  // unacknowledged one lands or replays -- exactly once either way.
  auto check = testing::MakeQuickReconnectClient(target, "check", std::chrono::seconds(20));
  int64_t acked = 0;
  int64_t expected_points = 0;
  for (auto& thread_batches : batches) {
    for (Batch& b : thread_batches) {
      auto again = check->AddPoints(b.request);
      ASSERT_TRUE(again.ok()) << b.request.request_id() << ": " << again.status().message();
      std::vector<std::string> names;
      for (const auto& p : again->points()) names.push_back(p.name());
      if (b.acked) {
        ++acked;
        EXPECT_TRUE(again->replayed()) << b.request.request_id();
        EXPECT_EQ(names, b.names) << b.request.request_id();
      }
      expected_points += kPointsPerBatch;
    }
  }
  std::vector<v1::Point> stored;
  ASSERT_TRUE(testing::ListAllPoints(*check, session_, &stored).ok());
  ASSERT_EQ(static_cast<int64_t>(stored.size()), expected_points) << "points stored twice or lost";
  std::map<std::string, int> per_request;
  for (size_t i = 0; i < stored.size(); ++i) {
    ASSERT_EQ(stored[i].name(), session_ + "/points/" + std::to_string(i + 1))
        << "point ids are not gapless";
    ++per_request[stored[i].request_id()];
  }
  for (const auto& [request_id, count] : per_request) {
    EXPECT_EQ(count, kPointsPerBatch) << request_id << " is not whole";
  }
  std::printf(
      "pg fault test: %lld calls, %lld transient failures (%lld during the stall, %lld of them "
      "UNAVAILABLE answers), %lld batches "
      "acknowledged, longest call %lld ms (deadline %lld ms), proxy connections %lld\n",
      static_cast<long long>(shared.calls.load()), static_cast<long long>(shared.transient.load()),
      static_cast<long long>(transient_during_stall),
      static_cast<long long>(unavailable_during_stall), static_cast<long long>(acked),
      static_cast<long long>(shared.longest_call_ms.load()),
      static_cast<long long>(kCallTimeout.count()), static_cast<long long>(proxy.connections()));
  EXPECT_EQ(server.Terminate(), 0) << server.stderr_text();
}

// A connection lost exactly at the commit. AddPoints is one statement that
// commits itself, so "at the commit" is when that statement is on the wire:
//   - cut before it reaches the database: nothing is stored;
//   - run and committed by the database, and its answer lost on the way back.
// handclaspd cannot tell these apart and must not guess: both are UNAVAILABLE
// saying the outcome is unknown and that a retry with the same request_id is
// safe. The retry then stores the batch (first case) or replays the stored
// one with its ids (second case): exactly once either way.
TEST_F(PgFaultE2e, ACommitCutInFlightIsReportedUnknownAndItsRetryLandsOnce) {
  ASSERT_NO_FATAL_FAILURE(StartThroughProxy("pg-commit-cut", "cut1"));
  FaultProxy& proxy = *proxy_;
  ServerProcess& server = *server_;
  const std::string& target = target_;
  auto batch = [&](const std::string& request_id) {
    v1::AddPointsRequest request;
    request.set_parent(session_);
    request.set_request_id(request_id);
    for (int i = 0; i < kPointsPerBatch; ++i) {
      v1::Point* p = request.add_points();
      p->mutable_b1_p_mm()->set_x(10.0 * i);
      p->mutable_b1_p_mm()->set_y(request_id.size());
      p->mutable_b2_p_mm()->set_x(-10.0 * i);
    }
    return request;
  };
  auto stored_names = [&](const std::string& request_id, int64_t* total) {
    std::vector<v1::Point> stored;
    EXPECT_TRUE(testing::ListAllPoints(*setup_, session_, &stored).ok());
    std::vector<std::string> names;
    for (size_t i = 0; i < stored.size(); ++i) {
      EXPECT_EQ(stored[i].name(), session_ + "/points/" + std::to_string(i + 1))
          << "point ids are not gapless";
      if (stored[i].request_id() == request_id) names.push_back(stored[i].name());
    }
    *total = static_cast<int64_t>(stored.size());
    return names;
  };
  // Every pool connection has run (and prepared) the statement before the
  // cuts: a cut then hits its execution, not its preparation.
  for (int i = 0; i < 20; ++i) {
    ASSERT_TRUE(setup_->AddPoints(batch("warm-" + std::to_string(i))).ok());
  }

  client::RetryPolicy once;
  once.max_attempts = 1;
  auto pusher = testing::MakeQuickReconnectClient(target, "pusher", kCallTimeout, once);
  int64_t expected_total = 20 * kPointsPerBatch;
  for (const FaultProxy::Cut how : {FaultProxy::Cut::kBeforeIt, FaultProxy::Cut::kAnswerLost}) {
    const bool committed = how == FaultProxy::Cut::kAnswerLost;
    const std::string request_id = committed ? "cut-answer-lost" : "cut-before-it";
    SCOPED_TRACE(request_id);
    // The statement's name is in the message that executes it.
    proxy.CutAt("add_points", how);
    auto cut = pusher->AddPoints(batch(request_id));
    ASSERT_FALSE(cut.ok());
    EXPECT_EQ(cut.status().code(), StatusCode::kUnavailable) << cut.status().message();
    EXPECT_EQ(cut.status().reason(), "STORE_UNAVAILABLE") << cut.status().message();
    EXPECT_NE(cut.status().message().find("the outcome of the commit is unknown"),
              std::string::npos)
        << cut.status().message();
    EXPECT_NE(cut.status().message().find("a retry with the same request_id is safe"),
              std::string::npos)
        << cut.status().message();
    ASSERT_TRUE(proxy.cut_fired()) << "the cut never happened: the test would prove nothing";
    proxy.CutAt("", how);  // disarmed (it fires once anyway)

    int64_t total = 0;
    const std::vector<std::string> before_retry = stored_names(request_id, &total);
    EXPECT_EQ(static_cast<int>(before_retry.size()), committed ? kPointsPerBatch : 0)
        << (committed ? "the committed batch is not stored whole"
                      : "a batch that never reached the database was stored");
    // The pusher's retry, with the same request_id.
    auto retried = pusher->AddPoints(batch(request_id));
    ASSERT_TRUE(retried.ok()) << retried.status().message();
    EXPECT_EQ(retried->replayed(), committed);
    std::vector<std::string> answered;
    for (const auto& p : retried->points()) answered.push_back(p.name());
    if (committed) {
      EXPECT_EQ(answered, before_retry) << "the replay names other points";
    }
    expected_total += kPointsPerBatch;
    const std::vector<std::string> after_retry = stored_names(request_id, &total);
    EXPECT_EQ(after_retry, answered) << "the batch is not stored exactly once";
    EXPECT_EQ(total, expected_total);
  }
  EXPECT_EQ(server.Terminate(), 0) << server.stderr_text();
}

// The start on PostgreSQL: a password in the URI is refused before anything
// connects (and is not echoed), an unreachable database is exit 1 with a
// clear error, and a good start logs the engine and the database, never the
// password.
TEST(PgStartE2e, PasswordsStayOffTheCommandLineAndAnUnreachableDatabaseIsExitOne) {
  const char* admin = std::getenv("HANDCLASP_TEST_PG_URI");
  const char* pg_dir = std::getenv("HANDCLASP_TEST_PG_DIR");
  if (admin == nullptr || pg_dir == nullptr) {
    GTEST_SKIP() << "no PostgreSQL test cluster (deploy/pg-cluster.sh start DIR; . DIR/env)";
  }
  const std::string dir = testing::MakeTempDir();
  const std::string database = testing::PostgresDatabaseFor("pg-start");
  std::string error;
  {
    std::string with_password = database;
    with_password.insert(with_password.find('@'), ":s3cret-in-uri");
    ServerProcess server(dir, with_password);
    EXPECT_FALSE(server.Start(&error, "127.0.0.1:0", std::chrono::seconds(10)));
    // Start reaps a child that exits before listening and says its status.
    EXPECT_NE(error.find("(status 2)"), std::string::npos) << error;
    EXPECT_NE(server.stderr_text().find("--db-password-file"), std::string::npos)
        << server.stderr_text();
    EXPECT_EQ(server.stderr_text().find("s3cret-in-uri"), std::string::npos)
        << server.stderr_text();
  }
  {
    FaultProxy closed(PortOf(database));
    ASSERT_TRUE(closed.ok());
    closed.refuse(true);  // a port where nothing answers
    ServerProcess server(dir, WithPort(database, closed.port()));
    server.set_extra_args({"--db-password-file", std::string(pg_dir) + "/password"});
    const auto start = Clock::now();
    EXPECT_FALSE(server.Start(&error, "127.0.0.1:0", std::chrono::seconds(20)));
    EXPECT_NE(error.find("(status 1)"), std::string::npos) << error;
    EXPECT_LT(Clock::now() - start, std::chrono::seconds(15));
    EXPECT_NE(server.stderr_text().find("cannot open the database"), std::string::npos)
        << server.stderr_text();
  }
  {
    std::string password;
    std::ifstream(std::string(pg_dir) + "/password") >> password;
    ASSERT_FALSE(password.empty());
    ServerProcess server(dir, database);
    server.set_extra_args({"--db-password-file", std::string(pg_dir) + "/password"});
    ASSERT_TRUE(server.Start(&error)) << error;
    ASSERT_TRUE(server.WaitServing()) << server.stderr_text();
    EXPECT_EQ(server.Terminate(), 0);
    const std::string log = server.stderr_text();
    EXPECT_NE(log.find("store engine: PostgreSQL"), std::string::npos) << log;
    EXPECT_NE(log.find("watches: woken by the database's notifications"), std::string::npos) << log;
    EXPECT_EQ(log.find(password), std::string::npos) << "the password is in the log";
  }
  testing::RemoveDir(dir);
}

}  // namespace
}  // namespace handclasp
