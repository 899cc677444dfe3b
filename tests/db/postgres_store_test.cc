// What is specific to the PostgreSQL engine (db/postgres_store.h): the
// history rules enforced by the database against raw SQL, migrations under
// the advisory lock, refusing newer and foreign databases, several Store
// objects (as several servers) on one database, the activation feed, and
// recovery from lost connections. The shared contract runs against this
// engine in store_test.cc and its siblings.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <map>
#include <mutex>
#include <pqxx/pqxx>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "db/postgres_migrations.h"
#include "db/postgres_pool.h"
#include "db/store.h"
#include "tests/db/pg_test_db.h"
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

using ::handclasp::testing::PgTestDatabase;
using testing::FakeClock;
using testing::MakeCalibration;
using testing::MakeCell;
using testing::MakePoints;

#define SKIP_WITHOUT_POSTGRES() \
  if (!PgTestDatabase::Available()) GTEST_SKIP() << PgTestDatabase::kUnavailableMessage

std::unique_ptr<Store> Open(const PgTestDatabase& db, const PostgresOptions& options = {}) {
  StatusOr<std::unique_ptr<Store>> store = Store::OpenPostgres(db.uri(), options);
  EXPECT_TRUE(store.ok()) << store.status().ToString();
  return store.ok() ? std::move(*store) : nullptr;
}

int64_t RawInt(const PgTestDatabase& db, const std::string& sql) {
  pqxx::connection c(db.uri());
  pqxx::nontransaction tx(c);
  return tx.exec(sql)[0][0].as<int64_t>();
}

// The statement must be refused by the schema (SQLSTATE 23000 from a
// history trigger) with a message containing `why`.
void ExpectRefused(const PgTestDatabase& db, const std::string& sql, const std::string& why) {
  pqxx::connection c(db.uri());
  try {
    pqxx::work tx(c);
    tx.exec(sql);
    tx.commit();
    ADD_FAILURE() << "not refused: " << sql;
  } catch (const pqxx::sql_error& e) {
    EXPECT_EQ(e.sqlstate(), "23000") << sql << ": " << e.what();
    EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << sql << ": " << e.what();
  }
}

// A cell with a closed session of 3 points (point 1 excluded), versions 1
// and 2, version 1 active and version 2 rejected.
void Populate(Store& store) {
  ASSERT_TRUE(store.CreateCell(MakeCell("c1")).ok());
  Session s;
  s.cell_id = "c1";
  s.opened_by = "alice";
  ASSERT_TRUE(store.CreateSession(s).ok());
  ASSERT_TRUE(store.AddPoints("c1", 1, "r1", MakePoints(3), "alice", "pc").ok());
  ASSERT_TRUE(store.ExcludePoint("c1", 1, 1, "bad", "alice").ok());
  RequestKey key{"close-1", testing::kHash, {}};
  ASSERT_TRUE(store.CloseSession("c1", 1, "alice", "", key).ok());
  ASSERT_TRUE(store.InsertCalibration(MakeCalibration("c1", 1, {2, 3})).ok());
  ASSERT_TRUE(store.InsertCalibration(MakeCalibration("c1", 1, {2, 3})).ok());
  ASSERT_TRUE(store.Activate("c1", 1, "bob", "first").ok());
  ASSERT_TRUE(store.Reject("c1", 2, "bob", "worse").ok());
}

TEST(PostgresStoreTest, HistoryCannotBeChangedEvenWithRawSql) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  std::unique_ptr<Store> store = Open(db);
  ASSERT_NE(store, nullptr);
  Populate(*store);

  // Append-only tables: no UPDATE, no DELETE.
  const std::pair<const char*, const char*> append_only[] = {
      {"points", "points are"},
      {"point_requests", "point requests are append-only"},
      {"point_exclusions", "point exclusions are append-only"},
      {"calibrations", "calibrations are immutable"},
      {"activations", "the activation log is append-only"},
      {"rejections", "the rejection log is append-only"},
      {"audit_events", "the audit log is append-only"},
      {"request_log", "the request log is append-only"},
  };
  for (const auto& [table, why] : append_only) {
    ExpectRefused(db, std::string("UPDATE ") + table + " SET cell_id = cell_id", why);
    ExpectRefused(db, std::string("DELETE FROM ") + table, why);
  }
  ExpectRefused(db, "UPDATE points SET p1_x = 0", "points are immutable");
  ExpectRefused(db, "DELETE FROM points", "points are never deleted");
  // TRUNCATE fires no row trigger; the statement triggers refuse it.
  ExpectRefused(db, "TRUNCATE audit_events", "the audit log is append-only");
  ExpectRefused(db, "TRUNCATE request_log", "the request log is append-only");
  ExpectRefused(db, "TRUNCATE activations", "the activation log is append-only");
  ExpectRefused(db, "TRUNCATE cells CASCADE", "never deleted");

  // Cells: never deleted; id and create time fixed (other fields may change).
  ExpectRefused(db, "DELETE FROM cells", "cells are never deleted");
  ExpectRefused(db, "UPDATE cells SET create_time = 0", "never change");
  ExpectRefused(db, "UPDATE cells SET id = 'c2'", "never change");
  // Sessions: setup and description fixed, OPEN -> CLOSED once.
  ExpectRefused(db, "DELETE FROM sessions", "sessions are never deleted");
  ExpectRefused(db, "UPDATE sessions SET mount1 = 'ceiling'", "recorded setup never changes");
  ExpectRefused(db, "UPDATE sessions SET description = 'x'", "description never changes");
  ExpectRefused(db, "UPDATE sessions SET state = 1, close_time = NULL, closed_by = NULL",
                "from OPEN to CLOSED, once");
  ExpectRefused(db, "UPDATE sessions SET close_time = close_time + 1", "from OPEN to CLOSED, once");

  // Numbering and the activation chain.
  const std::string calibration_insert =
      "INSERT INTO calibrations SELECT cell_id, {version}, session_id, r11, r12, r13, r21, r22, "
      "r23, r31, r32, r33, tx, ty, tz, qw, qx, qy, qz, euler_z1_deg, euler_y_deg, euler_z2_deg, "
      "model, estimator, options, point_ids, point_count, point_set_sha256, residuals, "
      "uncertainty, diagnostics, solver_summary, author, {time}, label, tool_offsets "
      "FROM calibrations WHERE version = 2";
  auto with = [](std::string sql, const std::string& version, const std::string& time) {
    sql.replace(sql.find("{version}"), 9, version);
    sql.replace(sql.find("{time}"), 6, time);
    return sql;
  };
  ExpectRefused(db, with(calibration_insert, "5", "create_time"), "allocated 1, 2, 3");
  ExpectRefused(db, with(calibration_insert, "2", "create_time"), "allocated 1, 2, 3");
  ExpectRefused(db, with(calibration_insert, "3", "0"), "create times never decrease");
  ExpectRefused(db,
                "INSERT INTO activations VALUES ('c1', 3, 1, 9000000000000000000, 'x', 'gap', 1)",
                "seq and time order");
  ExpectRefused(db,
                "INSERT INTO activations VALUES ('c1', 2, 1, 9000000000000000000, 'x', 'chain', 2)",
                "seq and time order");
  ExpectRefused(db, "INSERT INTO activations VALUES ('c1', 2, 1, 0, 'x', 'time', 1)",
                "seq and time order");
  ExpectRefused(
      db, "INSERT INTO activations VALUES ('c1', 2, 2, 9000000000000000000, 'x', 'rejected', 1)",
      "a rejected calibration cannot be activated");
  ExpectRefused(db, "INSERT INTO rejections VALUES ('c1', 1, 9000000000000000000, 'x', 'active')",
                "the active calibration cannot be rejected");

  // What the rules allow still works, and nothing above changed anything.
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM points"), 3);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM activations"), 1);
  pqxx::connection c(db.uri());
  pqxx::work tx(c);
  tx.exec("UPDATE cells SET display_name = 'renamed'");
  tx.commit();
}

TEST(PostgresStoreTest, ConcurrentOpensOfANewDatabaseMigrateOnce) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  constexpr int kOpeners = 8;
  std::vector<std::thread> threads;
  std::vector<Status> results(kOpeners);
  std::atomic<bool> go{false};
  threads.reserve(kOpeners);
  for (int i = 0; i < kOpeners; ++i) {
    threads.emplace_back([&, i] {
      while (!go) std::this_thread::yield();
      PostgresOptions options;
      options.pool_size = 1;
      StatusOr<std::unique_ptr<Store>> store = Store::OpenPostgres(db.uri(), options);
      results[i] = store.ok() ? (*store)->Ping() : store.status();
    });
  }
  go = true;
  for (std::thread& t : threads) t.join();
  // A step applied twice would fail (its tables exist): every open succeeded.
  for (const Status& s : results) EXPECT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM handclasp_schema"), 1);
  EXPECT_EQ(RawInt(db, "SELECT version FROM handclasp_schema"), 2);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM pg_trigger WHERE tgname = 'activations_in_order'"), 1);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM pg_proc WHERE proname = 'handclasp_add_points'"), 1);
}

// A database left at schema 1 (tables, no AddPoints function) is upgraded
// on open, and AddPoints then numbers on from the points it holds.
TEST(PostgresStoreTest, SchemaOneIsUpgradedOnOpen) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  {
    pqxx::connection c(db.uri());
    ASSERT_TRUE(internal::PgMigrate(c, 1).ok());
    pqxx::work tx(c);
    tx.exec(
        "INSERT INTO cells SELECT 'c1', '', '', 'r1', 'm', 'floor', 0, 0, 0, 'r2', 'm', "
        "'floor', 0, 0, 0, 'alice', 1");
    tx.exec(
        "INSERT INTO sessions (cell_id, id, state, mount1, mount2, tool1_x, tool1_y, "
        "tool1_z, tool2_x, tool2_y, tool2_z, opened_by, open_time) "
        "VALUES ('c1', 1, 1, 'floor', 'floor', 0, 0, 0, 0, 0, 0, 'alice', 1)");
    tx.exec(
        "INSERT INTO points (cell_id, session_id, id, p1_x, p1_y, p1_z, p2_x, p2_y, p2_z, "
        "request_id, actor, source, create_time) "
        "SELECT 'c1', 1, i, 0, 0, 0, 0, 0, 0, '', 'alice', 'pc', 1 "
        "FROM generate_series(1, 2) AS i");
    tx.commit();
  }
  EXPECT_EQ(RawInt(db, "SELECT version FROM handclasp_schema"), 1);
  std::unique_ptr<Store> store = Open(db);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(RawInt(db, "SELECT version FROM handclasp_schema"), internal::kLatestPgSchemaVersion);
  StatusOr<AddPointsResult> added = store->AddPoints("c1", 1, "r", MakePoints(2), "a", "pc");
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  EXPECT_EQ(added->point_ids, (std::vector<int64_t>{3, 4}));
  StatusOr<Session> s = store->GetSession("c1", 1);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->point_count, 4);
}

TEST(PostgresStoreTest, NewerSchemaIsRefusedAndLeftUntouched) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  {
    std::unique_ptr<Store> store = Open(db);
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->CreateCell(MakeCell("c1")).ok());
  }
  {
    pqxx::connection c(db.uri());
    pqxx::work tx(c);
    tx.exec("UPDATE handclasp_schema SET version = 99");
    tx.commit();
  }
  const int64_t objects = RawInt(db, "SELECT count(*) FROM pg_class");
  StatusOr<std::unique_ptr<Store>> store = Store::OpenPostgres(db.uri());
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition) << store.status().ToString();
  EXPECT_NE(store.status().message().find("upgrade handclaspd"), std::string::npos);
  EXPECT_EQ(RawInt(db, "SELECT version FROM handclasp_schema"), 99);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM pg_class"), objects);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM cells"), 1);
}

TEST(PostgresStoreTest, ADatabaseOfAnotherApplicationIsRefused) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  {
    pqxx::connection c(db.uri());
    pqxx::work tx(c);
    tx.exec("CREATE TABLE orders (id BIGINT PRIMARY KEY)");
    tx.commit();
  }
  StatusOr<std::unique_ptr<Store>> store = Store::OpenPostgres(db.uri());
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition) << store.status().ToString();
  EXPECT_NE(store.status().message().find("not a handclasp database"), std::string::npos);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM pg_class WHERE relname = 'handclasp_schema'"), 0);
}

TEST(PostgresStoreTest, UnreachableDatabaseIsUnavailableQuicklyAndHidesThePassword) {
  // A port nobody listens on: bind one, then close it.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  socklen_t len = sizeof(addr);
  ASSERT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  const int port = ntohs(addr.sin_port);
  ::close(fd);

  PostgresOptions options;
  options.password = "pw-that-must-not-leak";
  const auto start = std::chrono::steady_clock::now();
  StatusOr<std::unique_ptr<Store>> store = Store::OpenPostgres(
      "postgresql://handclasp@127.0.0.1:" + std::to_string(port) + "/handclasp", options);
  const auto elapsed = std::chrono::steady_clock::now() - start;
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kUnavailable) << store.status().ToString();
  EXPECT_EQ(store.status().message().find(options.password), std::string::npos);
  EXPECT_LT(elapsed, std::chrono::seconds(2));
}

TEST(PostgresStoreTest, DescribeNamesServerSchemaAndPlaceButNoPassword) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  std::unique_ptr<Store> store = Open(db);
  ASSERT_NE(store, nullptr);
  const std::string d = store->Describe();
  EXPECT_EQ(d.rfind("postgresql 15.", 0), 0u) << d;
  EXPECT_NE(d.find(", schema 2, handclasp@127.0.0.1:"), std::string::npos) << d;
  EXPECT_NE(d.find("/" + db.name()), std::string::npos) << d;
  EXPECT_TRUE(store->Ping().ok());
}

TEST(PostgresStoreTest, ABatchOfTenThousandPointsIsOneFastStatement) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  std::unique_ptr<Store> store = Open(db);
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateCell(MakeCell("c1")).ok());
  Session s;
  s.cell_id = "c1";
  ASSERT_TRUE(store->CreateSession(s).ok());
  std::vector<NewPoint> points = MakePoints(kMaxPointsPerBatch, 0.1);
  points[7].raw_pose1_json = R"({"convention":"abb","values":[1,2,"quote\" \\ {x}"]})";
  const auto start = std::chrono::steady_clock::now();
  StatusOr<AddPointsResult> added = store->AddPoints("c1", 1, "big", points, "a", "pc");
  const auto elapsed = std::chrono::steady_clock::now() - start;
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  EXPECT_EQ(added->point_ids.size(), points.size());
  EXPECT_LT(elapsed, std::chrono::seconds(3));
  std::cout << "AddPoints of " << points.size()
            << " points: " << std::chrono::duration_cast<std::chrono::milliseconds>(elapsed).count()
            << " ms\n";
  StatusOr<std::vector<Point>> all = store->GetAllPoints("c1", 1);
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    ASSERT_EQ((*all)[i].p1_mm, points[i].p1_mm) << i;  // doubles exact
    ASSERT_EQ((*all)[i].p2_mm, points[i].p2_mm) << i;
    ASSERT_EQ((*all)[i].raw_pose1_json, points[i].raw_pose1_json) << i;
  }
  // The replay compares all of them and writes nothing.
  StatusOr<AddPointsResult> again = store->AddPoints("c1", 1, "big", points, "a", "pc");
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_TRUE(again->replayed);
}

// Several servers on one database: threads on two stores push batches, and
// every batch is sent from both stores at once (a retry racing the first
// call). Each lands exactly once and the numbering has no gap.
TEST(PostgresStoreTest, RetriesRacingAcrossTwoStoresLandOnceWithoutGaps) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  PostgresOptions options;
  options.pool_size = 8;
  std::unique_ptr<Store> a = Open(db, options);
  std::unique_ptr<Store> b = Open(db, options);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(a->CreateCell(MakeCell("c1")).ok());
  Session s;
  s.cell_id = "c1";
  ASSERT_TRUE(a->CreateSession(s).ok());

  constexpr int kThreadsPerStore = 8;
  constexpr int kBatchesPerThread = 12;
  constexpr int kPointsPerBatch = 5;
  std::mutex mu;
  std::map<std::string, std::vector<std::vector<int64_t>>> answers;  // request id -> ids per call
  std::atomic<int> replays{0};
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int store = 0; store < 2; ++store) {
    for (int t = 0; t < kThreadsPerStore; ++t) {
      threads.emplace_back([&, store, t] {
        Store& target = store == 0 ? *a : *b;
        for (int j = 0; j < kBatchesPerThread; ++j) {
          const std::string id = "t" + std::to_string(t) + "-b" + std::to_string(j);
          StatusOr<AddPointsResult> r =
              target.AddPoints("c1", 1, id, MakePoints(kPointsPerBatch, 1000.0 * t + j), "a", "pc");
          if (!r.ok()) {
            ++failures;
            ADD_FAILURE() << id << ": " << r.status().ToString();
            continue;
          }
          if (r->replayed) ++replays;
          std::lock_guard<std::mutex> lock(mu);
          answers[id].push_back(r->point_ids);
        }
      });
    }
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  constexpr int kBatches = kThreadsPerStore * kBatchesPerThread;
  EXPECT_EQ(replays.load(), kBatches);  // of each pair of calls, one replayed
  ASSERT_EQ(static_cast<int>(answers.size()), kBatches);
  for (const auto& [id, calls] : answers) {
    ASSERT_EQ(calls.size(), 2u) << id;
    EXPECT_EQ(calls[0], calls[1]) << id;
  }
  const int64_t total = int64_t{kBatches} * kPointsPerBatch;
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM points"), total);
  EXPECT_EQ(RawInt(db, "SELECT max(id) FROM points"), total);  // 1..total, no gap
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM point_requests"), kBatches);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM audit_events WHERE action = 'AddPoints'"), kBatches);
}

// A store on `db` with cell c1 and its session 1.
std::unique_ptr<Store> OpenWithSession(const PgTestDatabase& db, const PostgresOptions& options) {
  std::unique_ptr<Store> store = Open(db, options);
  if (store == nullptr) return nullptr;
  Session session;
  session.cell_id = "c1";
  if (!store->CreateCell(MakeCell("c1")).ok() || !store->CreateSession(session).ok()) {
    ADD_FAILURE() << "cannot create cell c1 and its session";
    return nullptr;
  }
  return store;
}

// Makes the next `failures` INSERT statements into `table` fail with
// SQLSTATE `sqlstate` (a serialization failure or a deadlock, as PostgreSQL
// reports them), by a trigger in the test's database. The attempts are
// counted by a sequence, which a rollback does not undo.
void InjectConflicts(const PgTestDatabase& db, const std::string& table,
                     const std::string& sqlstate, int failures) {
  pqxx::connection c(db.uri());
  pqxx::work tx(c);
  tx.exec("DROP TRIGGER IF EXISTS injected_conflict ON " + table);
  tx.exec("DROP SEQUENCE IF EXISTS injected_attempts");
  tx.exec("CREATE SEQUENCE injected_attempts");
  tx.exec(
      "CREATE OR REPLACE FUNCTION injected_conflict() RETURNS trigger LANGUAGE plpgsql AS $$ "
      "BEGIN IF nextval('injected_attempts') <= " +
      std::to_string(failures) + " THEN RAISE EXCEPTION 'injected conflict' USING ERRCODE = '" +
      sqlstate + "'; END IF; RETURN NULL; END $$");
  tx.exec("CREATE TRIGGER injected_conflict BEFORE INSERT ON " + table +
          " FOR EACH STATEMENT EXECUTE FUNCTION injected_conflict()");
  tx.commit();
}

int64_t InjectedAttempts(const PgTestDatabase& db) {
  return RawInt(db, "SELECT last_value FROM injected_attempts");
}

// Write conflicts between instances are the store's to retry: a statement
// that fails with a serialization failure (40001) or a deadlock (40P01) is
// run again, the whole transaction, and the caller sees only the success;
// when conflicts go on past PostgresOptions::max_conflict_retries, ABORTED
// and nothing written. Covers both kinds of write: AddPoints (one statement
// that commits itself) and a transaction of several statements (Activate).
TEST(PostgresStoreTest, SerializationFailuresAndDeadlocksAreRetriedInsideTheStore) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  PostgresOptions options;
  options.max_conflict_retries = 3;
  std::unique_ptr<Store> store = OpenWithSession(db, options);
  ASSERT_NE(store, nullptr);

  // Two serialization failures, then success: one batch, stored once.
  InjectConflicts(db, "points", "40001", 2);
  StatusOr<AddPointsResult> added = store->AddPoints("c1", 1, "r1", MakePoints(3), "a", "pc");
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  EXPECT_EQ(added->point_ids, (std::vector<int64_t>{1, 2, 3}));
  EXPECT_FALSE(added->replayed);
  EXPECT_EQ(InjectedAttempts(db), 3);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM points"), 3);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM point_requests"), 1);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM audit_events WHERE action = 'AddPoints'"), 1);

  // Two deadlocks in a transaction of several statements, then success.
  RequestKey key{"close-1", testing::kHash, {}};
  ASSERT_TRUE(store->CloseSession("c1", 1, "a", "", key).ok());
  ASSERT_TRUE(store->InsertCalibration(MakeCalibration("c1", 1, {1, 2, 3})).ok());
  InjectConflicts(db, "activations", "40P01", 2);
  StatusOr<ActivationEvent> activated = store->Activate("c1", 1, "bob", "first");
  ASSERT_TRUE(activated.ok()) << activated.status().ToString();
  EXPECT_EQ(InjectedAttempts(db), 3);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM activations"), 1);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM audit_events WHERE action = 'ActivateCalibration'"),
            1);

  // Conflicts that do not end: 1 + max_conflict_retries attempts, then
  // ABORTED (the caller may retry later) and nothing written.
  Session s2;
  s2.cell_id = "c1";
  ASSERT_TRUE(store->CreateSession(s2).ok());
  InjectConflicts(db, "points", "40001", 1000);
  StatusOr<AddPointsResult> refused = store->AddPoints("c1", 2, "r2", MakePoints(2), "a", "pc");
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kAborted) << refused.status().ToString();
  EXPECT_NE(refused.status().message().find("conflicted with concurrent ones 4 times"),
            std::string::npos)
      << refused.status().ToString();
  EXPECT_EQ(InjectedAttempts(db), 4);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM points"), 3);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM point_requests"), 1);
}

// Concurrent AddPoints to one cell share a transaction (one commit and
// flush for the group, the cell's row lock taken once), and each still lands
// exactly once with gapless ids; with max_group_writes = 1 every write is
// its own transaction. A write the database refuses fails alone: its group
// runs again write by write, and the others commit.
TEST(PostgresStoreTest, ConcurrentAddPointsToOneCellShareATransaction) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  PostgresOptions options;
  options.pool_size = 8;
  std::unique_ptr<Store> store = OpenWithSession(db, options);
  ASSERT_NE(store, nullptr);
  // Every insert of a point whose request_id starts with "refused" fails as
  // a check constraint would (23514); the sequence counts those attempts.
  {
    pqxx::connection c(db.uri());
    pqxx::work tx(c);
    tx.exec("CREATE SEQUENCE refused_attempts");
    tx.exec(
        "CREATE FUNCTION refuse_marked() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
        "IF NEW.request_id LIKE 'refused%' THEN PERFORM nextval('refused_attempts'); "
        "RAISE EXCEPTION 'refused by the test' USING ERRCODE = '23514'; END IF; "
        "RETURN NEW; END $$");
    tx.exec(
        "CREATE TRIGGER refuse_marked BEFORE INSERT ON points FOR EACH ROW "
        "EXECUTE FUNCTION refuse_marked()");
    tx.commit();
  }

  constexpr int kThreads = 16;
  constexpr int kBatchesPerThread = 25;
  constexpr int kPointsPerBatch = 2;
  std::mutex mu;
  std::map<std::string, std::vector<int64_t>> ids;  // request id -> point ids
  std::atomic<int> refused{0};
  std::vector<std::thread> threads;
  threads.reserve(kThreads);
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int j = 0; j < kBatchesPerThread; ++j) {
        // Thread 0 sends every fifth batch marked: in a group with others.
        const bool marked = t == 0 && j % 5 == 0;
        const std::string id =
            (marked ? "refused-" : "t") + std::to_string(t) + "-" + std::to_string(j);
        StatusOr<AddPointsResult> r =
            store->AddPoints("c1", 1, id, MakePoints(kPointsPerBatch, 100.0 * t + j), "a", "pc");
        if (marked) {
          EXPECT_FALSE(r.ok()) << id;
          if (!r.ok()) {
            EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status().ToString();
            ++refused;
          }
          continue;
        }
        ASSERT_TRUE(r.ok()) << id << ": " << r.status().ToString();
        std::lock_guard<std::mutex> lock(mu);
        ids[id] = r->point_ids;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  const int kRefused = kBatchesPerThread / 5;
  EXPECT_EQ(refused.load(), kRefused);
  const int kAccepted = kThreads * kBatchesPerThread - kRefused;
  ASSERT_EQ(static_cast<int>(ids.size()), kAccepted);
  const int64_t total = int64_t{kAccepted} * kPointsPerBatch;
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM points"), total);
  EXPECT_EQ(RawInt(db, "SELECT max(id) FROM points"), total);  // 1..total, no gap
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM point_requests"), kAccepted);
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM audit_events WHERE action = 'AddPoints'"), kAccepted);
  // Each refused batch ran at least once alone; more attempts than refused
  // batches means some ran in a group first, which then ran write by write.
  const int64_t refused_attempts = RawInt(db, "SELECT last_value FROM refused_attempts");
  EXPECT_GE(refused_attempts, kRefused);

  const WriteStats stats = store->GetWriteStats();
  EXPECT_EQ(stats.writes, kThreads * kBatchesPerThread);
  EXPECT_LT(stats.transactions, stats.writes) << "no two writes shared a transaction";
  EXPECT_GT(stats.largest_group, 1);
  std::printf(
      "16 writers on one cell: %lld writes in %lld transactions, largest group %lld; "
      "refused batches tried %lld times\n",
      static_cast<long long>(stats.writes), static_cast<long long>(stats.transactions),
      static_cast<long long>(stats.largest_group), static_cast<long long>(refused_attempts));

  // Every accepted batch, sent again with its request_id, replays its ids.
  for (const auto& [id, point_ids] : ids) {
    StatusOr<AddPointsResult> again =
        store->AddPoints("c1", 1, id,
                         MakePoints(kPointsPerBatch, 100.0 * std::stoi(id.substr(1)) +
                                                         std::stoi(id.substr(id.find('-') + 1))),
                         "a", "pc");
    ASSERT_TRUE(again.ok()) << id << ": " << again.status().ToString();
    EXPECT_TRUE(again->replayed) << id;
    EXPECT_EQ(again->point_ids, point_ids) << id;
  }
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM points"), total);

  // One transaction per write when groups are turned off.
  PgTestDatabase db1;
  PostgresOptions single = options;
  single.max_group_writes = 1;
  std::unique_ptr<Store> alone = OpenWithSession(db1, single);
  ASSERT_NE(alone, nullptr);
  std::vector<std::thread> more;
  more.reserve(8);
  for (int t = 0; t < 8; ++t) {
    more.emplace_back([&, t] {
      for (int j = 0; j < 5; ++j) {
        EXPECT_TRUE(alone
                        ->AddPoints("c1", 1, "u" + std::to_string(t) + "-" + std::to_string(j),
                                    MakePoints(1), "a", "pc")
                        .ok());
      }
    });
  }
  for (std::thread& t : more) t.join();
  const WriteStats one_each = alone->GetWriteStats();
  EXPECT_EQ(one_each.writes, 40);
  EXPECT_EQ(one_each.transactions, 40);
  EXPECT_EQ(one_each.largest_group, 1);
}

TEST(PostgresStoreTest, ConcurrentActivationsFromTwoStoresKeepTheChain) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  std::unique_ptr<Store> a = Open(db);
  std::unique_ptr<Store> b = Open(db);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(a->CreateCell(MakeCell("c1")).ok());
  constexpr int kVersions = 4;
  for (int v = 0; v < kVersions; ++v) {
    ASSERT_TRUE(a->InsertCalibration(MakeCalibration("c1", std::nullopt, {})).ok());
  }
  std::atomic<int> activated{0};
  std::vector<std::thread> threads;
  threads.reserve(8);
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      Store& target = t % 2 == 0 ? *a : *b;
      for (int i = 0; i < 25; ++i) {
        const int64_t version = 1 + (t + i) % kVersions;
        StatusOr<ActivationEvent> e = target.Activate("c1", version, "bob", "load");
        if (e.ok()) {
          ++activated;
        } else {
          EXPECT_EQ(e.status().code(), StatusCode::kAlreadyExists) << e.status().ToString();
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  StatusOr<std::vector<ActivationEvent>> events = a->ListActivations("c1", 0, 1000);
  ASSERT_TRUE(events.ok());
  ASSERT_EQ(static_cast<int>(events->size()), activated.load());
  for (size_t i = 0; i < events->size(); ++i) {
    const ActivationEvent& e = (*events)[i];
    EXPECT_EQ(e.seq, static_cast<int64_t>(i) + 1);
    if (i == 0) {
      EXPECT_FALSE(e.previous_version.has_value());
      continue;
    }
    const ActivationEvent& prev = (*events)[i - 1];
    EXPECT_EQ(e.previous_version, prev.version) << e.seq;
    EXPECT_NE(e.version, prev.version) << e.seq;  // never "activate the active one"
    EXPECT_GE(e.activated_time_us, prev.activated_time_us) << e.seq;
  }
}

TEST(PostgresStoreTest, ActivationsThroughAnotherStoreAreNotifiedQuickly) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  std::unique_ptr<Store> a = Open(db);
  std::unique_ptr<Store> b = Open(db);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(b->CreateCell(MakeCell("c1")).ok());
  ASSERT_TRUE(b->InsertCalibration(MakeCalibration("c1", std::nullopt, {})).ok());

  std::mutex mu;
  std::condition_variable cv;
  std::vector<std::string> notified;
  ASSERT_TRUE(a->SubscribeActivations([&](const std::string& cell) {
    std::lock_guard<std::mutex> lock(mu);
    notified.push_back(cell);
    cv.notify_all();
  }));
  // LISTEN is issued by the listener's thread; give it a moment to start.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));

  const auto start = std::chrono::steady_clock::now();
  ASSERT_TRUE(b->Activate("c1", 1, "bob", "go").ok());
  std::unique_lock<std::mutex> lock(mu);
  ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(5), [&] { return !notified.empty(); }));
  const auto latency = std::chrono::steady_clock::now() - start;
  EXPECT_EQ(notified.front(), "c1");
  EXPECT_LT(latency, std::chrono::milliseconds(250));
  std::cout << "activation notified after "
            << std::chrono::duration_cast<std::chrono::microseconds>(latency).count() << " us\n";
  // A refused activation (already active) commits nothing and notifies nothing.
  lock.unlock();
  EXPECT_EQ(b->Activate("c1", 1, "bob", "again").status().code(), StatusCode::kAlreadyExists);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  lock.lock();
  EXPECT_EQ(notified.size(), 1u);
}

// Ends this database's store connections (not the test's own) from the
// cluster's admin database, waiting until they are gone.
int TerminateStoreBackends(const PgTestDatabase& db, const std::string& application) {
  pqxx::connection c(PgTestDatabase::AdminUri());
  pqxx::nontransaction tx(c);
  const pqxx::result r = tx.exec(
      "SELECT count(*) FILTER (WHERE pg_terminate_backend(pid, 5000)) FROM pg_stat_activity "
      "WHERE datname = " +
      tx.quote(db.name()) + " AND application_name = " + tx.quote(application));
  return r[0][0].as<int>();
}

TEST(PostgresStoreTest, LostConnectionsAreUnavailableOnceThenReplaced) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  FakeClock clock;
  std::atomic<bool> kill_in_transaction{false};
  PostgresOptions options;
  options.pool_size = 2;
  // The clock is read inside the write transaction: the hook ends the
  // backend there, between two statements of the transaction.
  options.clock_us = [&] {
    if (kill_in_transaction.exchange(false)) TerminateStoreBackends(db, "handclaspd");
    return clock.Get();
  };
  std::unique_ptr<Store> store = Open(db, options);
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateCell(MakeCell("c1")).ok());

  // 1. Lost in the middle of a write: UNAVAILABLE, nothing written.
  kill_in_transaction = true;
  Session s;
  s.cell_id = "c1";
  StatusOr<Session> lost = store->CreateSession(s);
  ASSERT_FALSE(lost.ok());
  EXPECT_EQ(lost.status().code(), StatusCode::kUnavailable) << lost.status().ToString();
  EXPECT_NE(lost.status().message().find("the database connection was lost"), std::string::npos)
      << lost.status().ToString();
  EXPECT_EQ(RawInt(db, "SELECT count(*) FROM sessions"), 0);
  // The next call gets a new connection, without a restart.
  StatusOr<Session> created = store->CreateSession(s);
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  EXPECT_EQ(created->id, 1);

  // 2. Idle connections ended behind the pool's back: found dead before
  // use and replaced, so the next calls succeed.
  EXPECT_GE(TerminateStoreBackends(db, "handclaspd"), 1);
  for (int i = 0; i < 4; ++i) {
    StatusOr<Cell> cell = store->GetCell("c1");
    EXPECT_TRUE(cell.ok()) << i << ": " << cell.status().ToString();
  }
  EXPECT_TRUE(store->AddPoints("c1", 1, "r", MakePoints(2), "a", "pc").ok());
}

// An int socket option of the connection's socket.
int SocketOption(pqxx::connection& c, int level, int name) {
  int value = -1;
  socklen_t size = sizeof(value);
  EXPECT_EQ(getsockopt(c.sock(), level, name, &value, &size), 0) << std::strerror(errno);
  return value;
}

// Connections to the database (the pool's and the listener's: both come
// from PgConnect) carry TCP keepalives and a bound on unacknowledged data,
// so that a database host gone without a reset ends them in about 25 s
// instead of leaving the listener waiting for good. Read back from the
// kernel, on real connections to the test cluster (TCP on 127.0.0.1).
TEST(PostgresStoreTest, ConnectionsCarryKeepalivesUnlessTheUriSetsThem) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  internal::PgConnectSettings settings;
  settings.uri = db.uri();
  StatusOr<std::unique_ptr<pqxx::connection>> c = internal::PgConnect(settings);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(SocketOption(**c, SOL_SOCKET, SO_KEEPALIVE), 1);
  EXPECT_EQ(SocketOption(**c, IPPROTO_TCP, TCP_KEEPIDLE), 10);
  EXPECT_EQ(SocketOption(**c, IPPROTO_TCP, TCP_KEEPINTVL), 5);
  EXPECT_EQ(SocketOption(**c, IPPROTO_TCP, TCP_KEEPCNT), 3);
  EXPECT_EQ(SocketOption(**c, IPPROTO_TCP, TCP_USER_TIMEOUT), 25000);

  // An operator's own value in the URI wins; the other defaults stay.
  settings.uri += (settings.uri.find('?') == std::string::npos ? "?" : "&");
  settings.uri += "keepalives_idle=42";
  EXPECT_EQ(internal::PgConnInfo(settings).find("keepalives_idle=10"), std::string::npos)
      << internal::PgConnInfo(settings);
  StatusOr<std::unique_ptr<pqxx::connection>> own = internal::PgConnect(settings);
  ASSERT_TRUE(own.ok()) << own.status().ToString();
  EXPECT_EQ(SocketOption(**own, IPPROTO_TCP, TCP_KEEPIDLE), 42);
  EXPECT_EQ(SocketOption(**own, IPPROTO_TCP, TCP_KEEPINTVL), 5);
}

TEST(PostgresStoreTest, TheListenerReconnectsAndAsksForAFullRepoll) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  std::unique_ptr<Store> store = Open(db);
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateCell(MakeCell("c1")).ok());
  ASSERT_TRUE(store->InsertCalibration(MakeCalibration("c1", std::nullopt, {})).ok());
  ASSERT_TRUE(store->InsertCalibration(MakeCalibration("c1", std::nullopt, {})).ok());
  std::mutex mu;
  std::condition_variable cv;
  std::vector<std::string> notified;
  ASSERT_TRUE(store->SubscribeActivations([&](const std::string& cell) {
    std::lock_guard<std::mutex> lock(mu);
    notified.push_back(cell);
    cv.notify_all();
  }));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ASSERT_EQ(TerminateStoreBackends(db, "handclaspd-listener"), 1);
  {
    std::unique_lock<std::mutex> lock(mu);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(5), [&] { return !notified.empty(); }));
    EXPECT_EQ(notified.front(), "");  // "something may have been missed"
  }
  ASSERT_TRUE(store->Activate("c1", 2, "bob", "after reconnect").ok());
  std::unique_lock<std::mutex> lock(mu);
  ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(5), [&] { return notified.size() >= 2; }));
  EXPECT_EQ(notified.back(), "c1");
}

TEST(PostgresStoreTest, StatementTimeoutIsDeadlineExceeded) {
  SKIP_WITHOUT_POSTGRES();
  PgTestDatabase db;
  PostgresOptions options;
  options.statement_timeout_ms = 300;
  std::unique_ptr<Store> store = Open(db, options);
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateCell(MakeCell("c1")).ok());
  // Another program holds the cell's row lock: the write waits for it
  // until statement_timeout cancels the statement.
  pqxx::connection c(db.uri());
  pqxx::work holder(c);
  holder.exec("SELECT 1 FROM cells WHERE id = 'c1' FOR UPDATE");
  Session s;
  s.cell_id = "c1";
  const auto start = std::chrono::steady_clock::now();
  StatusOr<Session> blocked = store->CreateSession(s);
  const auto elapsed = std::chrono::steady_clock::now() - start;
  ASSERT_FALSE(blocked.ok());
  EXPECT_EQ(blocked.status().code(), StatusCode::kDeadlineExceeded) << blocked.status().ToString();
  EXPECT_GE(elapsed, std::chrono::milliseconds(250));
  holder.abort();
  EXPECT_TRUE(store->CreateSession(s).ok());
}

}  // namespace
}  // namespace handclasp::db
