// `handclaspd migrate-store` end to end: a real handclaspd builds a history
// on a SQLite file through the client library (every table gets rows), is
// stopped, the real binary copies the file into a fresh PostgreSQL database,
// and a handclaspd on that database serves the same history byte for byte
// (cells, sessions, points with their exact coordinates, versions and their
// states, the activation log, "active at T", the audit log), answers a retry
// of a pre-migration request id as a replay and continues the numbering. A
// non-empty target is refused and left as it was; so is a second copy of the
// same file. Needs the PostgreSQL test cluster (tests/db/pg_test_db.h).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <pqxx/pqxx>
#include <string>
#include <vector>

#include "client/lib/client.h"
#include "tests/db/pg_test_db.h"
#include "tests/e2e/plant_util.h"
#include "tests/e2e/reliability_util.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using testing::CommandResult;
using testing::PgTestDatabase;
using testing::RunCommand;
using testing::ServerProcess;

constexpr const char* kTables[] = {
    "cells",        "sessions",    "points",     "point_requests", "point_exclusions",
    "calibrations", "activations", "rejections", "audit_events",   "request_log"};

// Coordinates whose last bits a decimal round trip with too few digits
// would lose (and a denormal).
const double kTrickyCoordinates_mm[] = {0.1 + 0.2,
                                        1.0 / 3.0,
                                        std::nextafter(1000.0, 2000.0),
                                        -999.9999999999999,
                                        123.45678901234567,
                                        4.9406564584124654e-324,
                                        2.2250738585072014e-308,
                                        -0.000123456789012345678};

bool SameBits(double a, double b) {
  uint64_t bits_a = 0;
  uint64_t bits_b = 0;
  std::memcpy(&bits_a, &a, sizeof(double));
  std::memcpy(&bits_b, &b, sizeof(double));
  return bits_a == bits_b;
}

// Rows per table of a PostgreSQL database (-1: the table does not exist).
std::map<std::string, int64_t> TableRows(const std::string& uri) {
  std::map<std::string, int64_t> rows;
  pqxx::connection c(uri);
  pqxx::read_transaction tx(c);
  for (const char* table : kTables) {
    const bool exists =
        tx.exec1(std::string("SELECT to_regclass('") + table + "') IS NOT NULL")[0].as<bool>();
    rows[table] =
        exists ? tx.exec1(std::string("SELECT count(*) FROM ") + table)[0].as<int64_t>() : -1;
  }
  return rows;
}

// Everything a client can read about a cell, serialized, for comparison.
struct CellSnapshot {
  std::string cell;
  std::vector<std::string> sessions;
  std::map<std::string, std::vector<client::v1::Point>> points;  // by session name
  std::vector<std::string> calibrations;
  std::vector<std::string> activations;
  std::map<int64_t, std::string> active_at;  // time (us) -> calibration or the error code
  std::vector<std::string> audit;
  int64_t max_audit_sequence = 0;
};

int64_t Micros(const google::protobuf::Timestamp& t) {
  return t.seconds() * 1000000 + t.nanos() / 1000;
}

class MigrateStoreE2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!PgTestDatabase::Available()) GTEST_SKIP() << PgTestDatabase::kUnavailableMessage;
    // The source is a SQLite file whatever engine the other suites run on.
    unsetenv("HANDCLASP_TEST_ENGINE");
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    db_path_ = dir_ + "/var/handclasp.db";
  }

  void TearDown() override {
    client_.reset();
    server_.reset();
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  void Start(const std::string& db) {
    client_.reset();
    server_ = std::make_unique<ServerProcess>(dir_, db);
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
    ConnectionOptions options;
    options.target = server_->target();
    options.actor = "migrate-test";
    client_ = std::make_unique<Client>(options);
  }

  void Stop() {
    client_.reset();
    ASSERT_EQ(server_->Terminate(), 0) << server_->stderr_text();
    server_.reset();
  }

  CommandResult Migrate(const std::string& uri) {
    return RunCommand(dir_, HANDCLASPD_PATH, {"migrate-store", "--from", db_path_, "--to", uri},
                      std::chrono::seconds(600));
  }

  // A history in which every table has rows: two cells; in c1 a closed
  // session with two request-id batches, an excluded point, three solved
  // versions, activations 1, 2 and back to 1 (a rollback), a rejection of
  // 3; an open session with the tricky coordinates; in c2 one activated
  // version. Every write carries a request id (the client makes one up).
  void MakeHistory() {
    for (const char* id : {"c1", "c2"}) {
      client::v1::Cell cell;
      cell.set_display_name(std::string("Cell ") + id);
      cell.mutable_robot1()->set_mount("floor");
      cell.mutable_robot2()->set_mount("wall");
      ASSERT_TRUE(client_->CreateCell(id, cell).ok());
    }
    auto s1 = client_->CreateSession("cells/c1", client::v1::Session(), "create-s1");
    ASSERT_TRUE(s1.ok()) << s1.status().ToString();
    session1_ = s1->name();
    batch1_ = testing::PlantPoints(session1_, 12, 1, "batch-1");
    auto added = client_->AddPoints(batch1_);
    ASSERT_TRUE(added.ok()) << added.status().ToString();
    for (const auto& p : added->points()) batch1_names_.push_back(p.name());
    ASSERT_TRUE(client_->AddPoints(testing::PlantPoints(session1_, 8, 2, "batch-2")).ok());
    ASSERT_TRUE(
        client_->ExcludePoint(session1_ + "/points/3", "bumped the tool", "exclude-3").ok());
    client::v1::SolveSessionRequest solve;
    solve.set_name(session1_);
    for (int i = 1; i <= 3; ++i) {
      solve.set_request_id("solve-" + std::to_string(i));
      solve.set_label("run " + std::to_string(i));
      auto solved = client_->SolveSession(solve);
      ASSERT_TRUE(solved.ok()) << solved.status().ToString();
    }
    ASSERT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/1", "first", "act-1").ok());
    ASSERT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/2", "better", "act-2").ok());
    ASSERT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/1", "rollback", "act-3").ok());
    ASSERT_TRUE(client_->RejectCalibration("cells/c1/calibrations/3", "outlier", "rej-3").ok());
    ASSERT_TRUE(client_->CloseSession(session1_, "close-s1").ok());

    auto s2 = client_->CreateSession("cells/c1", client::v1::Session(), "create-s2");
    ASSERT_TRUE(s2.ok());
    session2_ = s2->name();
    client::v1::AddPointsRequest tricky;
    tricky.set_parent(session2_);
    tricky.set_request_id("tricky");
    for (const double v : kTrickyCoordinates_mm) {
      client::v1::Point* p = tricky.add_points();
      p->mutable_b1_p_mm()->set_x(v);
      p->mutable_b1_p_mm()->set_y(-v);
      p->mutable_b1_p_mm()->set_z(v * 7);
      p->mutable_b2_p_mm()->set_x(v / 3);
      p->mutable_b2_p_mm()->set_y(v + 1);
      p->mutable_b2_p_mm()->set_z(-v * 11);
    }
    ASSERT_TRUE(client_->AddPoints(tricky).ok());

    auto c2s = client_->CreateSession("cells/c2", client::v1::Session());
    ASSERT_TRUE(c2s.ok());
    ASSERT_TRUE(client_->AddPoints(testing::PlantPoints(c2s->name(), 10, 3)).ok());
    client::v1::SolveSessionRequest solve2;
    solve2.set_name(c2s->name());
    ASSERT_TRUE(client_->SolveSession(solve2).ok());
    ASSERT_TRUE(client_->ActivateCalibration("cells/c2/calibrations/1", "go").ok());
  }

  CellSnapshot Snapshot(const std::string& cell) {
    CellSnapshot s;
    auto got = client_->GetCell(cell);
    EXPECT_TRUE(got.ok()) << got.status().ToString();
    if (got.ok()) s.cell = got->SerializeAsString();
    client::v1::ListSessionsRequest sessions;
    sessions.set_parent(cell);
    sessions.set_page_size(1000);
    auto listed = client_->ListSessions(sessions);
    EXPECT_TRUE(listed.ok()) << listed.status().ToString();
    if (listed.ok()) {
      for (const auto& session : listed->sessions()) {
        s.sessions.push_back(session.SerializeAsString());
        EXPECT_TRUE(
            testing::ListAllPoints(*client_, session.name(), &s.points[session.name()]).ok());
      }
    }
    std::vector<client::v1::Calibration> calibrations;
    EXPECT_TRUE(testing::ListAllCalibrations(*client_, cell, &calibrations).ok());
    for (const auto& c : calibrations) s.calibrations.push_back(c.SerializeAsString());
    // The activation log, replayed from the start by a watch.
    client::v1::WatchCalibrationsRequest watch_request;
    watch_request.set_parent(cell);
    watch_request.set_after_sequence(0);
    auto watch = client_->WatchCalibrations(watch_request, std::chrono::seconds(2));
    std::vector<int64_t> times_us;
    client::v1::ActivationEvent event;
    while (watch->Next(&event)) {
      s.activations.push_back(event.SerializeAsString());
      times_us.push_back(Micros(event.event_time()));
    }
    // "Active at T": before the first event, at each event, just before it.
    if (!times_us.empty()) times_us.push_back(times_us.front() - 1000000);
    for (const int64_t t : std::vector<int64_t>(times_us)) times_us.push_back(t - 1);
    for (const int64_t t : times_us) {
      client::v1::GetCalibrationRequest request;
      request.set_name(cell + "/calibrations/active");
      request.mutable_active_time()->set_seconds(t / 1000000);
      request.mutable_active_time()->set_nanos(static_cast<int>(t % 1000000) * 1000);
      auto active = client_->GetCalibration(request);
      s.active_at[t] = active.ok() ? active->name() + " " + active->SerializeAsString()
                                   : std::string(StatusCodeName(active.status().code()));
    }
    std::string token;
    do {
      client::v1::ListAuditEventsRequest request;
      request.set_parent(cell);
      request.set_page_size(1000);
      request.set_page_token(token);
      auto page = client_->ListAuditEvents(request);
      EXPECT_TRUE(page.ok()) << page.status().ToString();
      if (!page.ok()) break;
      for (const auto& e : page->events()) {
        s.audit.push_back(e.SerializeAsString());
        s.max_audit_sequence = std::max(s.max_audit_sequence, e.sequence());
      }
      token = page->next_page_token();
    } while (!token.empty());
    return s;
  }

  static void ExpectSame(const CellSnapshot& before, const CellSnapshot& after,
                         const std::string& cell) {
    EXPECT_EQ(after.cell, before.cell) << cell;
    EXPECT_EQ(after.sessions, before.sessions) << cell;
    ASSERT_EQ(after.points.size(), before.points.size()) << cell;
    for (const auto& [session, points] : before.points) {
      const auto& copied = after.points.at(session);
      ASSERT_EQ(copied.size(), points.size()) << session;
      for (size_t i = 0; i < points.size(); ++i) {
        EXPECT_EQ(copied[i].SerializeAsString(), points[i].SerializeAsString()) << points[i].name();
      }
    }
    EXPECT_EQ(after.calibrations, before.calibrations) << cell;
    EXPECT_EQ(after.activations, before.activations) << cell;
    EXPECT_EQ(after.active_at, before.active_at) << cell;
    EXPECT_EQ(after.audit, before.audit) << cell;
  }

  std::string dir_;
  std::string db_path_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Client> client_;
  std::string session1_;
  std::string session2_;
  client::v1::AddPointsRequest batch1_;
  std::vector<std::string> batch1_names_;
};

TEST_F(MigrateStoreE2eTest, CopiesEveryTableAndServesTheSameHistoryFromPostgres) {
  Start(db_path_);
  MakeHistory();
  if (HasFatalFailure()) return;
  const CellSnapshot c1 = Snapshot("cells/c1");
  const CellSnapshot c2 = Snapshot("cells/c2");
  ASSERT_EQ(c1.activations.size(), 3u);
  ASSERT_EQ(c1.calibrations.size(), 3u);
  Stop();

  PgTestDatabase target;
  const CommandResult migrated = Migrate(target.uri());
  ASSERT_EQ(migrated.exit_code, 0) << migrated.out << migrated.err;
  EXPECT_NE(migrated.out.find("verified: row counts equal in all 10 tables"), std::string::npos)
      << migrated.out;
  EXPECT_NE(migrated.out.find("4 calibrations' point_set_sha256 recomputed"), std::string::npos)
      << migrated.out;
  // Every table got rows, as many as the source has.
  for (const auto& [table, rows] : TableRows(target.uri())) EXPECT_GT(rows, 0) << table;
  EXPECT_EQ(TableRows(target.uri())["calibrations"], 4);
  EXPECT_EQ(TableRows(target.uri())["activations"], 4);

  Start(target.uri());
  ExpectSame(c1, Snapshot("cells/c1"), "cells/c1");
  ExpectSame(c2, Snapshot("cells/c2"), "cells/c2");

  // The tricky coordinates, bit for bit.
  std::vector<client::v1::Point> tricky;
  ASSERT_TRUE(testing::ListAllPoints(*client_, session2_, &tricky).ok());
  ASSERT_EQ(tricky.size(), std::size(kTrickyCoordinates_mm));
  for (size_t i = 0; i < tricky.size(); ++i) {
    const double v = kTrickyCoordinates_mm[i];
    EXPECT_TRUE(SameBits(tricky[i].b1_p_mm().x(), v)) << i;
    EXPECT_TRUE(SameBits(tricky[i].b1_p_mm().z(), v * 7)) << i;
    EXPECT_TRUE(SameBits(tricky[i].b2_p_mm().x(), v / 3)) << i;
    EXPECT_TRUE(SameBits(tricky[i].b2_p_mm().z(), -v * 11)) << i;
  }

  // Retries of requests made before the migration are replays.
  auto replay = client_->AddPoints(batch1_);
  ASSERT_TRUE(replay.ok()) << replay.status().ToString();
  EXPECT_TRUE(replay->replayed());
  ASSERT_EQ(replay->points_size(), static_cast<int>(batch1_names_.size()));
  for (int i = 0; i < replay->points_size(); ++i) {
    EXPECT_EQ(replay->points(i).name(), batch1_names_[static_cast<size_t>(i)]);
  }
  auto session_replay = client_->CreateSession("cells/c1", client::v1::Session(), "create-s1");
  ASSERT_TRUE(session_replay.ok()) << session_replay.status().ToString();
  EXPECT_EQ(session_replay->name(), session1_);
  auto activate_replay = client_->ActivateCalibration("cells/c1/calibrations/2", "better", "act-2");
  ASSERT_TRUE(activate_replay.ok()) << activate_replay.status().ToString();

  // New writes continue the numbering.
  auto s3 = client_->CreateSession("cells/c1", client::v1::Session());
  ASSERT_TRUE(s3.ok()) << s3.status().ToString();
  EXPECT_EQ(s3->name(), "cells/c1/sessions/3");
  auto more = client_->AddPoints(testing::PlantPoints(session2_, 2, 9));
  ASSERT_TRUE(more.ok()) << more.status().ToString();
  EXPECT_EQ(more->points(0).name(),
            session2_ + "/points/" + std::to_string(std::size(kTrickyCoordinates_mm) + 1));
  client::v1::SolveSessionRequest solve;
  solve.set_name(session1_);
  auto v4 = client_->SolveSession(solve);
  ASSERT_TRUE(v4.ok()) << v4.status().ToString();
  EXPECT_EQ(v4->name(), "cells/c1/calibrations/4");
  ASSERT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/4", "after the move").ok());
  const CellSnapshot now = Snapshot("cells/c1");
  ASSERT_EQ(now.activations.size(), 4u);
  client::v1::ActivationEvent fourth;
  ASSERT_TRUE(fourth.ParseFromString(now.activations.back()));
  EXPECT_EQ(fourth.sequence(), 4);
  EXPECT_EQ(fourth.previous_version(), 1);
  // The audit log goes on after the copied sequence numbers.
  EXPECT_GT(now.max_audit_sequence, std::max(c1.max_audit_sequence, c2.max_audit_sequence));
  EXPECT_EQ(now.audit.size(), c1.audit.size() + 4);
}

TEST_F(MigrateStoreE2eTest, NonEmptyTargetIsRefusedAndLeftUnchanged) {
  Start(db_path_);
  MakeHistory();
  if (HasFatalFailure()) return;
  Stop();

  // A database a handclaspd already wrote to.
  PgTestDatabase used;
  Start(used.uri());
  client::v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  ASSERT_TRUE(client_->CreateCell("other", cell).ok());
  Stop();
  const auto used_before = TableRows(used.uri());
  const CommandResult refused = Migrate(used.uri());
  EXPECT_EQ(refused.exit_code, 1) << refused.out << refused.err;
  EXPECT_NE(refused.err.find("is not empty (1 cell(s); rows in cells, audit_events)"),
            std::string::npos)
      << refused.err;
  EXPECT_NE(refused.err.find("nothing was changed"), std::string::npos) << refused.err;
  EXPECT_EQ(TableRows(used.uri()), used_before);

  // The same file twice: the second copy is refused, the first one stays.
  PgTestDatabase target;
  const CommandResult first = Migrate(target.uri());
  ASSERT_EQ(first.exit_code, 0) << first.out << first.err;
  const auto after_first = TableRows(target.uri());
  const CommandResult second = Migrate(target.uri());
  EXPECT_EQ(second.exit_code, 1) << second.out << second.err;
  EXPECT_NE(second.err.find("is not empty"), std::string::npos) << second.err;
  EXPECT_EQ(TableRows(target.uri()), after_first);
}

TEST_F(MigrateStoreE2eTest, RefusesWhatIsNotAHandclaspFileAndPasswordsOnTheCommandLine) {
  PgTestDatabase target;
  {
    std::ofstream junk(dir_ + "/junk.db");
    junk << "not a database at all, but long enough to look like a header of one............";
  }
  CommandResult junk = RunCommand(
      dir_, HANDCLASPD_PATH, {"migrate-store", "--from", dir_ + "/junk.db", "--to", target.uri()});
  EXPECT_EQ(junk.exit_code, 1) << junk.out << junk.err;
  EXPECT_NE(junk.err.find("is not a handclasp SQLite file"), std::string::npos) << junk.err;
  // An empty file is not turned into a store either.
  { std::ofstream empty(dir_ + "/empty.db"); }
  CommandResult empty = RunCommand(
      dir_, HANDCLASPD_PATH, {"migrate-store", "--from", dir_ + "/empty.db", "--to", target.uri()});
  EXPECT_EQ(empty.exit_code, 1) << empty.out << empty.err;
  EXPECT_NE(empty.err.find("is not a handclasp SQLite file"), std::string::npos) << empty.err;
  CommandResult missing = RunCommand(
      dir_, HANDCLASPD_PATH, {"migrate-store", "--from", dir_ + "/none.db", "--to", target.uri()});
  EXPECT_EQ(missing.exit_code, 2) << missing.out << missing.err;
  // The target was not touched: not even the schema was created.
  for (const auto& [table, rows] : TableRows(target.uri())) EXPECT_EQ(rows, -1) << table;

  std::string with_password = target.uri();
  with_password.insert(with_password.find('@'), ":secret");
  CommandResult password = RunCommand(
      dir_, HANDCLASPD_PATH, {"migrate-store", "--from", dir_ + "/junk.db", "--to", with_password});
  EXPECT_EQ(password.exit_code, 2) << password.out << password.err;
  EXPECT_NE(password.err.find("--to: the PostgreSQL URI carries a password"), std::string::npos)
      << password.err;
  EXPECT_EQ(password.err.find("secret"), std::string::npos) << password.err;
}

// By hand (--gtest_also_run_disabled_tests): the time to migrate a store of
// 1,000 versions and 10,000 points.
TEST_F(MigrateStoreE2eTest, DISABLED_TimesAThousandVersionsAndTenThousandPoints) {
  Start(db_path_);
  client::v1::Cell cell;
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  ASSERT_TRUE(client_->CreateCell("big", cell).ok());
  auto small = client_->CreateSession("cells/big", client::v1::Session());
  ASSERT_TRUE(small.ok());
  ASSERT_TRUE(client_->AddPoints(testing::PlantPoints(small->name(), 12, 1)).ok());
  auto large = client_->CreateSession("cells/big", client::v1::Session());
  ASSERT_TRUE(large.ok());
  for (int b = 0; b < 10; ++b) {
    ASSERT_TRUE(client_->AddPoints(testing::PlantPoints(large->name(), 988, 10 + b)).ok());
  }
  client::v1::SolveSessionRequest solve;
  solve.set_name(small->name());
  for (int v = 1; v <= 1000; ++v) {
    ASSERT_TRUE(client_->SolveSession(solve).ok()) << v;
    if (v % 10 == 0) {
      ASSERT_TRUE(client_
                      ->ActivateCalibration("cells/big/calibrations/" + std::to_string(v),
                                            "step " + std::to_string(v))
                      .ok());
    }
  }
  Stop();
  PgTestDatabase target;
  const auto start = std::chrono::steady_clock::now();
  const CommandResult migrated = Migrate(target.uri());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_EQ(migrated.exit_code, 0) << migrated.out << migrated.err;
  std::printf("%s\nmigrate-store took %.2f s (whole process)\n", migrated.out.c_str(), seconds);
}

}  // namespace
}  // namespace handclasp
