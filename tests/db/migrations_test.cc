// Migrations: from empty, from each earlier version (data written at that
// version survives), refusal of newer and foreign files, per-connection
// settings.
#include "db/migrations.h"

#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "db/sqlite_connection.h"
#include "db/store.h"
#include "tests/db/old_schema.h"
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

using internal::kLatestSchemaVersion;
using testing::RawDb;
using testing::TempDir;

TEST(Migrations, FromEmptyCreatesLatestSchemaInWalMode) {
  TempDir dir;
  const std::string path = dir.File("h.db");
  {
    StatusOr<std::unique_ptr<Store>> store = Store::OpenSqlite(path);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    EXPECT_NE((*store)->Describe().find("schema " + std::to_string(kLatestSchemaVersion)),
              std::string::npos);
  }
  RawDb raw(path);
  EXPECT_EQ(raw.Int("PRAGMA user_version"), kLatestSchemaVersion);
  EXPECT_EQ(raw.Int("PRAGMA application_id"), internal::kApplicationId);
  EXPECT_EQ(raw.Column("PRAGMA journal_mode"), std::vector<std::string>{"wal"});
  for (const char* table :
       {"cells", "sessions", "points", "point_requests", "point_exclusions", "calibrations",
        "activations", "rejections", "audit_events", "request_log"}) {
    EXPECT_EQ(raw.Int(std::string("SELECT count(*) FROM sqlite_schema WHERE "
                                  "type = 'table' AND name = '") +
                      table + "'"),
              1)
        << table;
  }
}

TEST(Migrations, FromEachEarlierVersionKeepsData) {
  for (int from = 0; from < kLatestSchemaVersion; ++from) {
    SCOPED_TRACE("from schema version " + std::to_string(from));
    TempDir dir;
    const std::string path = dir.File("h.db");
    {
      ASSERT_NO_FATAL_FAILURE(testing::MakeOldFile(path, from));
      RawDb raw(path);
      ASSERT_EQ(raw.Int("PRAGMA user_version"), from);
    }
    StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path);
    ASSERT_TRUE(opened.ok()) << opened.status().ToString();
    Store& store = **opened;
    {
      RawDb raw(path);
      EXPECT_EQ(raw.Int("PRAGMA user_version"), kLatestSchemaVersion);
    }
    if (from == 0) {
      // An empty, unversioned file became a handclasp database.
      StatusOr<Page<Cell>> cells = store.ListCells(0, "");
      ASSERT_TRUE(cells.ok());
      EXPECT_TRUE(cells->items.empty());
      continue;
    }
    StatusOr<Cell> cell = store.GetCell("old");
    ASSERT_TRUE(cell.ok()) << cell.status().ToString();
    EXPECT_EQ(cell->robot2.mount, "ceiling");
    EXPECT_EQ(cell->robot2.tool_offset_mm[2], 2.0);
    EXPECT_EQ(cell->create_time_us, 100);

    StatusOr<Session> session = store.GetSession("old", 1);
    ASSERT_TRUE(session.ok()) << session.status().ToString();
    EXPECT_EQ(session->description, "");  // column added by migration 3
    EXPECT_EQ(session->point_count, 2);

    StatusOr<std::vector<Point>> points = store.GetAllPoints("old", 1);
    ASSERT_TRUE(points.ok());
    ASSERT_EQ(points->size(), 2u);
    EXPECT_EQ((*points)[1].raw_pose1_json, R"({"convention":"abb"})");
    EXPECT_EQ((*points)[1].source, "ipv4:10.0.0.1");

    // The exactly-once record of the old batch still holds.
    std::vector<NewPoint> again(2);
    again[0].p1_mm = {1, 2, 3};
    again[0].p2_mm = {4, 5, 6};
    again[1].p1_mm = {7, 8, 9};
    again[1].p2_mm = {10, 11, 12};
    again[1].raw_pose1_json = R"({"convention":"abb"})";
    StatusOr<AddPointsResult> replay = store.AddPoints("old", 1, "req-1", again, "carol", "x");
    ASSERT_TRUE(replay.ok()) << replay.status().ToString();
    EXPECT_TRUE(replay->replayed);
    EXPECT_EQ(replay->point_ids, (std::vector<int64_t>{1, 2}));

    StatusOr<ActiveCalibration> active = store.GetActiveCalibration("old", {});
    ASSERT_TRUE(active.ok()) << active.status().ToString();
    EXPECT_EQ(active->calibration.version, 1);
    EXPECT_EQ(active->calibration.state, CalibrationState::kActive);
    EXPECT_EQ(active->calibration.label, "");  // added by migration 3
    EXPECT_EQ(active->calibration.point_ids, (std::vector<int64_t>{1, 2}));
    EXPECT_EQ(active->calibration.b1_R_b2[4], -1.0);
    EXPECT_EQ(active->calibration.residuals_json, "[0.5,0.25]");
    EXPECT_EQ(active->activation.activated_time_us, 500);

    // Migration 4 recorded the old changes in the audit log, in time order,
    // with the actors and times the old tables kept. (A file already at
    // schema 4 or later has no back-fill: its store wrote the events, and the
    // rows this test writes behind its back have none.)
    StatusOr<Page<AuditEvent>> audit = store.ListAuditEvents("old", 0, "");
    ASSERT_TRUE(audit.ok()) << audit.status().ToString();
    if (from >= 4) {
      EXPECT_TRUE(audit->items.empty());
      // Migration 5 starts an empty request log.
      RawDb raw(path);
      EXPECT_EQ(raw.Int("SELECT count(*) FROM request_log"), 0);
    } else {
      std::vector<std::string> actions;
      std::vector<int64_t> times_us;
      for (const AuditEvent& e : audit->items) {
        actions.push_back(e.action);
        times_us.push_back(e.time_us);
        EXPECT_EQ(e.actor, "carol");
      }
      EXPECT_EQ(actions, (std::vector<std::string>{"ActivateCalibration", "CreateCalibration",
                                                   "AddPoints", "CreateSession", "CreateCell"}));
      EXPECT_EQ(times_us, (std::vector<int64_t>{500, 400, 300, 200, 100}));
      ASSERT_EQ(audit->items.size(), 5u);
      EXPECT_EQ(audit->items[2].peer, "ipv4:10.0.0.1");  // the points' source
      EXPECT_EQ(audit->items[2].resource, "cells/old/sessions/1");
      EXPECT_NE(audit->items[2].details_json.find(R"("points":2)"), std::string::npos)
          << audit->items[2].details_json;
      EXPECT_EQ(audit->items[0].peer, "unknown (before schema 4)");
    }

    // And the migrated file takes new versions.
    Calibration next = testing::MakeCalibration("old", 1, {2});
    next.label = "after migration";
    StatusOr<Calibration> stored = store.InsertCalibration(next);
    ASSERT_TRUE(stored.ok()) << stored.status().ToString();
    EXPECT_EQ(stored->version, 2);
    EXPECT_EQ(stored->label, "after migration");
  }
}

TEST(Migrations, MigratingAgainIsANoOp) {
  TempDir dir;
  const std::string path = dir.File("h.db");
  ASSERT_TRUE(Store::OpenSqlite(path).ok());
  ASSERT_TRUE(Store::OpenSqlite(path).ok());
  RawDb raw(path);
  EXPECT_TRUE(internal::Migrate(raw.get()).ok());
  EXPECT_EQ(raw.Int("PRAGMA user_version"), kLatestSchemaVersion);
}

TEST(Migrations, ConcurrentOpensOfANewFileMigrateOnce) {
  TempDir dir;
  const std::string path = dir.File("h.db");
  std::vector<std::thread> threads;
  std::vector<int> ok(4, 0);
  threads.reserve(4);
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      StatusOr<std::unique_ptr<Store>> store = Store::OpenSqlite(path);
      ok[i] = store.ok() ? 1 : 0;
      if (!store.ok()) ADD_FAILURE() << store.status().ToString();
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(ok, std::vector<int>(4, 1));
  RawDb raw(path);
  EXPECT_EQ(raw.Int("PRAGMA user_version"), kLatestSchemaVersion);
}

TEST(Migrations, RefusesANewerFileAndLeavesItAlone) {
  TempDir dir;
  const std::string path = dir.File("h.db");
  ASSERT_TRUE(Store::OpenSqlite(path).ok());
  {
    RawDb raw(path);
    ASSERT_EQ(raw.Exec("PRAGMA user_version = 7"), SQLITE_OK);
  }
  StatusOr<std::unique_ptr<Store>> store = Store::OpenSqlite(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(
      store.status().message().find("database schema version 7 is newer than this handclaspd "
                                    "(supports up to " +
                                    std::to_string(kLatestSchemaVersion) + "); upgrade handclaspd"),
      std::string::npos)
      << store.status().message();
  RawDb raw(path);
  EXPECT_EQ(raw.Int("PRAGMA user_version"), 7);
}

TEST(Migrations, RefusesAnotherApplicationsDatabase) {
  TempDir dir;
  const std::string path = dir.File("other.db");
  {
    RawDb raw(path);
    ASSERT_EQ(raw.Exec("CREATE TABLE t (x)"), SQLITE_OK);
  }
  StatusOr<std::unique_ptr<Store>> store = Store::OpenSqlite(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(store.status().message().find("not a handclasp database"), std::string::npos)
      << store.status().message();

  const std::string tagged = dir.File("tagged.db");
  {
    RawDb raw(tagged);
    ASSERT_EQ(raw.Exec("PRAGMA application_id = 42; PRAGMA user_version = 1;"), SQLITE_OK);
  }
  store = Store::OpenSqlite(tagged);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
}

TEST(Migrations, GarbageFileIsDataLoss) {
  TempDir dir;
  const std::string path = dir.File("garbage.db");
  {
    std::ofstream out(path, std::ios::binary);
    for (int i = 0; i < 4096; ++i) out.put(static_cast<char>(i * 7 + 3));
  }
  StatusOr<std::unique_ptr<Store>> store = Store::OpenSqlite(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kDataLoss) << store.status().ToString();
}

TEST(Migrations, MissingFileWithoutCreateIsRefused) {
  TempDir dir;
  SqliteOptions options;
  options.create_if_missing = false;
  StatusOr<std::unique_ptr<Store>> store = Store::OpenSqlite(dir.File("missing.db"), options);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(Store::OpenSqlite(":memory:").status().code(), StatusCode::kInvalidArgument);
}

TEST(Connection, EveryConnectionGetsTheDurableSettings) {
  TempDir dir;
  const std::string path = dir.File("h.db");
  ASSERT_TRUE(Store::OpenSqlite(path).ok());
  for (bool reader : {false, true}) {
    SCOPED_TRACE(reader ? "reader" : "writer");
    internal::ConnectionOptions options;
    options.reader = reader;
    options.busy_timeout_ms = 1234;
    StatusOr<std::unique_ptr<internal::Connection>> c = internal::Connection::Open(path, options);
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    EXPECT_EQ(*(*c)->QueryInt("PRAGMA synchronous"), 2);  // FULL
    EXPECT_EQ(*(*c)->QueryInt("PRAGMA foreign_keys"), 1);
    EXPECT_EQ(*(*c)->QueryInt("PRAGMA busy_timeout"), 1234);
    EXPECT_EQ(*(*c)->QueryInt("PRAGMA query_only"), reader ? 1 : 0);
  }
}

TEST(Connection, SqliteCodesMapToClearErrors) {
  struct Case {
    int rc;
    StatusCode code;
    const char* text;
  };
  const Case cases[] = {
      {SQLITE_BUSY, StatusCode::kUnavailable, "retry"},
      {SQLITE_BUSY_SNAPSHOT, StatusCode::kUnavailable, "retry"},
      {SQLITE_LOCKED, StatusCode::kUnavailable, "retry"},
      {SQLITE_CONSTRAINT_PRIMARYKEY, StatusCode::kAlreadyExists, "constraint"},
      {SQLITE_CONSTRAINT_UNIQUE, StatusCode::kAlreadyExists, "constraint"},
      {SQLITE_CONSTRAINT_FOREIGNKEY, StatusCode::kFailedPrecondition, "constraint"},
      {SQLITE_CONSTRAINT_TRIGGER, StatusCode::kFailedPrecondition, "constraint"},
      {SQLITE_CONSTRAINT_CHECK, StatusCode::kInvalidArgument, "constraint"},
      {SQLITE_CONSTRAINT_NOTNULL, StatusCode::kInvalidArgument, "constraint"},
      {SQLITE_FULL, StatusCode::kResourceExhausted, "disk full"},
      {SQLITE_NOMEM, StatusCode::kResourceExhausted, "memory"},
      {SQLITE_CORRUPT, StatusCode::kDataLoss, "damaged"},
      {SQLITE_NOTADB, StatusCode::kDataLoss, "damaged"},
      {SQLITE_IOERR_FSYNC, StatusCode::kUnavailable, "I/O"},
      {SQLITE_READONLY, StatusCode::kUnavailable, "readonly"},
      {SQLITE_CANTOPEN, StatusCode::kFailedPrecondition, "open"},
      {SQLITE_MISUSE, StatusCode::kInternal, "misuse"},
      {SQLITE_ERROR, StatusCode::kInternal, "error"},
  };
  for (const Case& c : cases) {
    Status e = internal::SqliteError(nullptr, c.rc, "write cells/c1");
    EXPECT_EQ(e.code(), c.code) << c.rc << " " << e.ToString();
    EXPECT_EQ(e.engine_code(), c.rc);
    EXPECT_EQ(e.message().rfind("write cells/c1: ", 0), 0u) << e.message();
    EXPECT_NE(e.message().find(c.text), std::string::npos) << e.message();
  }
}

}  // namespace
}  // namespace handclasp::db
