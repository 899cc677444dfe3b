// Store contract tests: the immutable history, states, "active at T",
// reopening, concurrency and query plans.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <set>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "db/sqlite_connection.h"
#include "db/sqlite_queries.h"
#include "db/store.h"
#include "tests/db/store_fixture.h"
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

// --- immutability ------------------------------------------------------------

// The interface has no way to change or remove history.
template <typename T, typename = void>
struct HasUpdateCalibration : std::false_type {};
template <typename T>
struct HasUpdateCalibration<T, std::void_t<decltype(&T::UpdateCalibration)>> : std::true_type {};
template <typename T, typename = void>
struct HasDeleteCalibration : std::false_type {};
template <typename T>
struct HasDeleteCalibration<T, std::void_t<decltype(&T::DeleteCalibration)>> : std::true_type {};
template <typename T, typename = void>
struct HasDeleteActivation : std::false_type {};
template <typename T>
struct HasDeleteActivation<T, std::void_t<decltype(&T::DeleteActivation)>> : std::true_type {};
static_assert(!HasUpdateCalibration<Store>::value);
static_assert(!HasDeleteCalibration<Store>::value);
static_assert(!HasDeleteActivation<Store>::value);

TEST_P(StoreTest, HistoryCannotBeChangedEvenWithRawSql) {
  MakeCellWithPoints("c1", 3);
  ASSERT_EQ(Insert("c1"), 1);
  ASSERT_EQ(Insert("c1"), 2);
  ASSERT_TRUE(store_->Activate("c1", 1, "bob", "first").ok());
  ASSERT_TRUE(store_->Reject("c1", 2, "bob", "bad").ok());
  ASSERT_TRUE(store_->ExcludePoint("c1", 1, 2, "outlier", "bob").ok());
  ASSERT_TRUE(store_->CloseSession("c1", 1, "bob").ok());

  struct Attempt {
    const char* sql;
    const char* message;
  };
  const Attempt attempts[] = {
      {"UPDATE calibrations SET tx = 0 WHERE cell_id = 'c1'", "calibrations are immutable"},
      {"DELETE FROM calibrations", "calibrations are immutable"},
      {"DELETE FROM activations", "the activation log is append-only"},
      {"UPDATE activations SET version = 2", "append-only"},
      {"DELETE FROM rejections", "append-only"},
      {"UPDATE rejections SET reason = ''", "append-only"},
      {"UPDATE points SET p1_x = 0", "points are immutable"},
      {"DELETE FROM points", "never deleted"},
      {"DELETE FROM point_exclusions", "append-only"},
      {"DELETE FROM point_requests", "append-only"},
      {"UPDATE sessions SET state = 1, close_time = NULL", "only go from OPEN to CLOSED"},
      {"UPDATE sessions SET mount1 = 'wall'", "never changes"},
      {"DELETE FROM sessions", "never deleted"},
      {"DELETE FROM cells", "never deleted"},
      {"UPDATE cells SET id = 'c9'", "never change"},
      // Activation log rules hold at the SQL level too.
      {"INSERT INTO activations VALUES ('c1', 2, 2, 10, 'x', 'y', 1)",
       "rejected calibration cannot be activated"},
      {"INSERT INTO activations VALUES ('c1', 5, 1, 10, 'x', 'y', 1)", "seq and time order"},
  };
  for (const Attempt& a : attempts) {
    const RawOutcome raw = RawExec(a.sql);
    EXPECT_TRUE(raw.refused) << a.sql << " -> " << raw.message;
    EXPECT_NE(raw.message.find(a.message), std::string::npos) << a.sql << " -> " << raw.message;
  }
  if (engine() == Engine::kPostgres) {
    // TRUNCATE bypasses row triggers: a statement trigger refuses it.
    for (const char* table : {"calibrations", "activations", "audit_events", "points"}) {
      const RawOutcome raw = RawExec(std::string("TRUNCATE ") + table + " CASCADE");
      EXPECT_TRUE(raw.refused) << table << " -> " << raw.message;
    }
  }
  EXPECT_EQ(RawInt("SELECT count(*) FROM calibrations"), 2);
  EXPECT_EQ(RawInt("SELECT count(*) FROM activations"), 1);
  EXPECT_EQ(StateOf("c1", 1), CalibrationState::kActive);
  EXPECT_EQ(StateOf("c1", 2), CalibrationState::kRejected);
}

// --- state derivation
// ----------------------------------------------------------

TEST_P(StoreTest, StatesFollowTheActivationAndRejectionLogs) {
  MakeCellWithPoints("c1", 3);
  for (int i = 1; i <= 4; ++i) ASSERT_EQ(Insert("c1"), i);
  for (int v = 1; v <= 4; ++v) {
    EXPECT_EQ(StateOf("c1", v), CalibrationState::kCandidate);
  }
  EXPECT_EQ(store_->GetActiveCalibration("c1", {}).status().code(), StatusCode::kNotFound);

  clock_.Set(2'000'000);
  StatusOr<ActivationEvent> e1 = store_->Activate("c1", 1, "bob", "first");
  ASSERT_TRUE(e1.ok()) << e1.status().ToString();
  EXPECT_EQ(e1->seq, 1);
  EXPECT_FALSE(e1->previous_version.has_value());
  EXPECT_EQ(e1->activated_time_us, 2'000'000);
  EXPECT_EQ(StateOf("c1", 1), CalibrationState::kActive);

  clock_.Set(3'000'000);
  StatusOr<ActivationEvent> e2 = store_->Activate("c1", 2, "bob", "better");
  ASSERT_TRUE(e2.ok());
  EXPECT_EQ(e2->seq, 2);
  EXPECT_EQ(e2->previous_version, 1);
  EXPECT_EQ(StateOf("c1", 1), CalibrationState::kSuperseded);
  EXPECT_EQ(StateOf("c1", 2), CalibrationState::kActive);

  StatusOr<Rejection> rej = store_->Reject("c1", 3, "carol", "residuals");
  ASSERT_TRUE(rej.ok()) << rej.status().ToString();
  StatusOr<Calibration> v3 = store_->GetCalibration("c1", 3);
  ASSERT_TRUE(v3.ok());
  EXPECT_EQ(v3->state, CalibrationState::kRejected);
  ASSERT_TRUE(v3->rejection.has_value());
  EXPECT_EQ(v3->rejection->actor, "carol");
  EXPECT_EQ(v3->rejection->reason, "residuals");
  EXPECT_EQ(v3->rejection->reject_time_us, 3'000'000);

  EXPECT_EQ(store_->Activate("c1", 3, "bob", "x").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->Reject("c1", 3, "bob", "x").status().code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(store_->Reject("c1", 2, "bob", "x").status().code(),
            StatusCode::kFailedPrecondition);  // the active one
  EXPECT_EQ(store_->Activate("c1", 2, "bob", "x").status().code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(store_->Activate("c1", 9, "bob", "x").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->Activate("zz", 1, "bob", "x").status().code(), StatusCode::kNotFound);

  // Rollback: activating an older version appends an event.
  clock_.Set(4'000'000);
  StatusOr<ActivationEvent> e3 = store_->Activate("c1", 1, "bob", "rollback");
  ASSERT_TRUE(e3.ok());
  EXPECT_EQ(e3->seq, 3);
  EXPECT_EQ(e3->previous_version, 2);
  EXPECT_EQ(StateOf("c1", 1), CalibrationState::kActive);
  EXPECT_EQ(StateOf("c1", 2), CalibrationState::kSuperseded);
  EXPECT_EQ(StateOf("c1", 4), CalibrationState::kCandidate);
  // A superseded version can be rejected, and then never comes back.
  ASSERT_TRUE(store_->Reject("c1", 2, "carol", "drifted").ok());
  EXPECT_EQ(StateOf("c1", 2), CalibrationState::kRejected);
  EXPECT_EQ(store_->Activate("c1", 2, "bob", "x").status().code(), StatusCode::kFailedPrecondition);

  StatusOr<std::vector<ActivationEvent>> log = store_->ListActivations("c1", 0, 0);
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 3u);
  EXPECT_EQ((*log)[0].version, 1);
  EXPECT_EQ((*log)[1].version, 2);
  EXPECT_EQ((*log)[2].version, 1);
  EXPECT_EQ((*log)[2].reason, "rollback");
  log = store_->ListActivations("c1", 2, 0);
  ASSERT_TRUE(log.ok());
  ASSERT_EQ(log->size(), 1u);
  EXPECT_EQ((*log)[0].seq, 3);
  log = store_->ListActivations("c1", 0, 2);
  ASSERT_TRUE(log.ok());
  EXPECT_EQ(log->size(), 2u);
  EXPECT_EQ(store_->ListActivations("zz", 0, 0).status().code(), StatusCode::kNotFound);
}

// --- active at T
// -----------------------------------------------------------------

TEST_P(StoreTest, ActiveAtTimeAtTheBoundaries) {
  MakeCellWithPoints("c1", 3);
  for (int i = 1; i <= 3; ++i) ASSERT_EQ(Insert("c1"), i);
  const int64_t t1 = 1'700'000'000'000'000;  // 2023-11-14, in us
  const int64_t t2 = t1 + 3'600'000'000;     // an hour later
  clock_.Set(t1);
  ASSERT_TRUE(store_->Activate("c1", 1, "bob", "a").ok());
  clock_.Set(t2);
  ASSERT_TRUE(store_->Activate("c1", 2, "bob", "b").ok());

  auto active_at = [&](int64_t t) -> int64_t {
    StatusOr<ActiveCalibration> a = store_->GetActiveCalibration("c1", t);
    if (!a.ok()) {
      EXPECT_EQ(a.status().code(), StatusCode::kNotFound) << a.status().ToString();
      return 0;
    }
    EXPECT_EQ(a->calibration.version, a->activation.version);
    return a->calibration.version;
  };
  EXPECT_EQ(active_at(t1 - 1), 0);  // before any activation: NOT_FOUND
  EXPECT_EQ(active_at(std::numeric_limits<int64_t>::min()), 0);
  EXPECT_EQ(active_at(t1), 1);  // exactly at the activation time
  EXPECT_EQ(active_at(t1 + 1), 1);
  EXPECT_EQ(active_at(t2 - 1), 1);  // 1 us before the next activation
  EXPECT_EQ(active_at(t2), 2);
  EXPECT_EQ(active_at(std::numeric_limits<int64_t>::max()), 2);

  StatusOr<ActiveCalibration> at = store_->GetActiveCalibration("c1", t2 - 1);
  ASSERT_TRUE(at.ok());
  EXPECT_EQ(at->activation.seq, 1);
  EXPECT_EQ(at->activation.activated_time_us, t1);
  // The record's state is the current one.
  EXPECT_EQ(at->calibration.state, CalibrationState::kSuperseded);
  StatusOr<ActiveCalibration> now = store_->GetActiveCalibration("c1", {});
  ASSERT_TRUE(now.ok());
  EXPECT_EQ(now->calibration.version, 2);
  EXPECT_EQ(now->activation.seq, 2);

  // Two activations in the same microsecond: the later event wins at T.
  ASSERT_TRUE(store_->Activate("c1", 3, "bob", "c").ok());
  EXPECT_EQ(active_at(t2), 3);
  EXPECT_EQ(active_at(t2 - 1), 1);

  // A clock that steps back never reorders the log.
  clock_.Set(t1 - 5);
  StatusOr<ActivationEvent> back = store_->Activate("c1", 1, "bob", "d");
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->activated_time_us, t2);
  EXPECT_EQ(active_at(t2), 1);
  EXPECT_EQ(store_->GetActiveCalibration("zz", t1).status().code(), StatusCode::kNotFound);
}

// --- history paging
// ----------------------------------------------------------------

TEST_P(StoreTest, ListCalibrationsNewestFirstWithFiltersAndTokens) {
  MakeCellWithPoints("c1", 3);
  MakeCellWithPoints("c2", 3);
  for (int i = 1; i <= 25; ++i) {
    clock_.Set(100 * i);  // version v created at 100 v
    ASSERT_EQ(Insert("c1"), i);
    if (i % 5 == 0) {
      ASSERT_EQ(Insert("c2"), i / 5);
    }
  }
  ASSERT_TRUE(store_->Activate("c1", 10, "bob", "").ok());
  ASSERT_TRUE(store_->Activate("c1", 20, "bob", "").ok());
  ASSERT_TRUE(store_->Reject("c1", 15, "bob", "").ok());

  auto list_all = [&](const CalibrationFilter& filter, int page_size, int* pages) {
    std::vector<int64_t> versions;
    std::string token;
    *pages = 0;
    do {
      StatusOr<Page<Calibration>> page = store_->ListCalibrations("c1", filter, page_size, token);
      EXPECT_TRUE(page.ok()) << page.status().ToString();
      if (!page.ok()) break;
      for (const Calibration& c : page->items) versions.push_back(c.version);
      token = page->next_page_token;
      ++*pages;
    } while (!token.empty());
    return versions;
  };
  int pages = 0;
  std::vector<int64_t> all = list_all({}, 10, &pages);
  EXPECT_EQ(pages, 3);
  ASSERT_EQ(all.size(), 25u);
  for (int i = 0; i < 25; ++i) EXPECT_EQ(all[i], 25 - i);

  CalibrationFilter window;
  window.since_us = 500;   // inclusive: version 5
  window.until_us = 1200;  // exclusive: up to version 11
  EXPECT_EQ(list_all(window, 3, &pages), (std::vector<int64_t>{11, 10, 9, 8, 7, 6, 5}));
  EXPECT_EQ(pages, 3);
  window.since_us = 501;
  window.until_us = 1201;
  EXPECT_EQ(list_all(window, 100, &pages), (std::vector<int64_t>{12, 11, 10, 9, 8, 7, 6}));
  window.since_us = 5000;  // after everything
  window.until_us = std::nullopt;
  EXPECT_TRUE(list_all(window, 10, &pages).empty());
  EXPECT_EQ(pages, 1);
  window.since_us = 900;
  window.until_us = 900;  // empty window
  EXPECT_TRUE(list_all(window, 10, &pages).empty());

  CalibrationFilter by_state;
  by_state.state = CalibrationState::kActive;
  EXPECT_EQ(list_all(by_state, 10, &pages), (std::vector<int64_t>{20}));
  by_state.state = CalibrationState::kSuperseded;
  EXPECT_EQ(list_all(by_state, 10, &pages), (std::vector<int64_t>{10}));
  by_state.state = CalibrationState::kRejected;
  EXPECT_EQ(list_all(by_state, 10, &pages), (std::vector<int64_t>{15}));
  by_state.state = CalibrationState::kCandidate;
  by_state.until_us = 1000;
  EXPECT_EQ(list_all(by_state, 4, &pages), (std::vector<int64_t>{9, 8, 7, 6, 5, 4, 3, 2, 1}));
  EXPECT_EQ(pages, 3);

  // Views.
  CalibrationFilter basic;
  basic.view = CalibrationView::kBasic;
  StatusOr<Page<Calibration>> page = store_->ListCalibrations("c1", basic, 1, "");
  ASSERT_TRUE(page.ok());
  ASSERT_EQ(page->items.size(), 1u);
  EXPECT_TRUE(page->items[0].residuals_json.empty());
  EXPECT_TRUE(page->items[0].point_ids.empty());
  EXPECT_EQ(page->items[0].point_set_sha256, testing::kHash);
  EXPECT_EQ(page->items[0].b1_t_b2_mm[0], 1000.5);
  page = store_->ListCalibrations("c1", {}, 1, "");
  ASSERT_TRUE(page.ok());
  EXPECT_EQ(page->items[0].residuals_json, "[0.1,0.2]");
  EXPECT_EQ(page->items[0].point_ids, (std::vector<int64_t>{1, 2, 3}));

  // Tokens belong to one list call.
  EXPECT_EQ(store_->ListCalibrations("c2", {}, 1, page->next_page_token).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->ListCalibrations("c1", basic, 1, page->next_page_token).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->ListCalibrations("c1", {}, 1, "garbage").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->ListCalibrations("zz", {}, 1, "").status().code(), StatusCode::kNotFound);
  // Large page sizes are clamped, not refused.
  page = store_->ListCalibrations("c2", {}, 1'000'000, "");
  ASSERT_TRUE(page.ok());
  EXPECT_EQ(page->items.size(), 5u);
}

TEST_P(StoreTest, CreateTimesNeverGoBackwards) {
  MakeCellWithPoints("c1", 3);
  clock_.Set(5000);
  ASSERT_EQ(Insert("c1"), 1);
  clock_.Set(4000);  // NTP stepped the clock back
  StatusOr<Calibration> v2 = store_->InsertCalibration(MakeCalibration("c1", 1, {1}));
  ASSERT_TRUE(v2.ok());
  EXPECT_EQ(v2->create_time_us, 5000);
}

// --- reopen
// ------------------------------------------------------------------------

TEST_P(StoreTest, ReopenKeepsEverything) {
  MakeCellWithPoints("c1", 4);
  ASSERT_EQ(Insert("c1"), 1);
  ASSERT_EQ(Insert("c1"), 2);
  clock_.Set(9'000'000);
  ASSERT_TRUE(store_->Activate("c1", 2, "bob", "go").ok());
  ASSERT_TRUE(store_->Reject("c1", 1, "bob", "no").ok());
  ASSERT_TRUE(store_->ExcludePoint("c1", 1, 4, "slipped", "bob").ok());
  const StatusOr<Calibration> before = store_->GetCalibration("c1", 2);
  ASSERT_TRUE(before.ok());

  Open();  // closes and reopens the file
  StatusOr<Calibration> after = store_->GetCalibration("c1", 2);
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  EXPECT_EQ(after->b1_R_b2, before->b1_R_b2);
  EXPECT_EQ(after->point_ids, before->point_ids);
  EXPECT_EQ(after->create_time_us, before->create_time_us);
  EXPECT_EQ(after->state, CalibrationState::kActive);
  EXPECT_EQ(StateOf("c1", 1), CalibrationState::kRejected);
  EXPECT_EQ(store_->GetSession("c1", 1)->excluded_count, 1);
  EXPECT_EQ(store_->GetSession("c1", 1)->point_count, 4);
  EXPECT_EQ(store_->GetActiveCalibration("c1", 9'000'000)->calibration.version, 2);
  // The exactly-once record survives too.
  StatusOr<AddPointsResult> replay =
      store_->AddPoints("c1", 1, "r0", MakePoints(4), "alice", "peer");
  ASSERT_TRUE(replay.ok());
  EXPECT_TRUE(replay->replayed);
  EXPECT_EQ(Insert("c1"), 3);
}

// --- concurrency
// -------------------------------------------------------------------

TEST_P(StoreTest, ManyThreadsReadAndWriteConsistently) {
  MakeCellWithPoints("c1", 3);
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  threads.reserve(8);
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 25; ++i) {
        if (t % 2 == 0) {
          if (!store_->InsertCalibration(MakeCalibration("c1", 1, {1})).ok()) {
            ++failures;
          }
        } else {
          StatusOr<Page<Calibration>> page = store_->ListCalibrations("c1", {}, 5, "");
          if (!page.ok()) ++failures;
          if (page.ok() && !page->items.empty() &&
              page->items.front().version < static_cast<int64_t>(page->items.size())) {
            ++failures;
          }
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  StatusOr<Page<Calibration>> page = store_->ListCalibrations("c1", {}, 1, "");
  ASSERT_TRUE(page.ok());
  EXPECT_EQ(page->items[0].version, 100);
}

TEST_F(SqliteStoreTest, AWriterHeldElsewhereIsUnavailableNotAHang) {
  MakeCellWithPoints("c1", 3);
  SqliteOptions options;
  options.busy_timeout_ms = 50;
  options.clock_us = clock_.Fn();
  StatusOr<std::unique_ptr<Store>> impatient = Store::OpenSqlite(path_, options);
  ASSERT_TRUE(impatient.ok());
  RawDb raw(path_);
  ASSERT_EQ(raw.Exec("BEGIN IMMEDIATE"), SQLITE_OK);
  StatusOr<Calibration> r = (*impatient)->InsertCalibration(MakeCalibration("c1", 1, {1}));
  EXPECT_EQ(r.status().code(), StatusCode::kUnavailable) << r.status().ToString();
  EXPECT_EQ(r.status().engine_code() & 0xff, SQLITE_BUSY);
  // Readers are not blocked by a writer (WAL).
  EXPECT_TRUE((*impatient)->GetCell("c1").ok());
  ASSERT_EQ(raw.Exec("ROLLBACK"), SQLITE_OK);
  EXPECT_TRUE((*impatient)->InsertCalibration(MakeCalibration("c1", 1, {1})).ok());
  EXPECT_TRUE((*impatient)->Ping().ok());
}

// --- query plans
// -------------------------------------------------------------------

// The "detail" lines of EXPLAIN QUERY PLAN for `sql`.
std::vector<std::string> ExplainQueryPlan(sqlite3* db, const char* sql) {
  std::vector<std::string> details;
  sqlite3_stmt* st = nullptr;
  const std::string explain = std::string("EXPLAIN QUERY PLAN ") + sql;
  EXPECT_EQ(sqlite3_prepare_v2(db, explain.c_str(), -1, &st, nullptr), SQLITE_OK)
      << sqlite3_errmsg(db);
  while (sqlite3_step(st) == SQLITE_ROW) {
    details.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(st, 3)));
  }
  sqlite3_finalize(st);
  return details;
}

TEST_F(SqliteStoreTest, HotQueriesUseIndexesNotScans) {
  // Several cells, so that statistics (after ANALYZE) look like a real
  // file: one cell is a small part of each table.
  for (const char* cell : {"a", "b", "c", "d", "e", "f"}) {
    MakeCellWithPoints(cell, 3);
    for (int i = 1; i <= 40; ++i) {
      clock_.Set(clock_.Get() + 10);
      ASSERT_EQ(Insert(cell), i);
      if (i % 5 == 0) {
        ASSERT_TRUE(store_->Activate(cell, i, "b", "").ok());
      }
    }
  }
  const struct {
    const char* name;
    const char* sql;
  } queries[] = {
      {"list history", internal::kListCalibrationsSql},
      {"get version", internal::kSelectCalibrationSql},
      {"first version at/after", internal::kFirstVersionAtOrAfterSql},
      {"last version before", internal::kLastVersionBeforeSql},
      {"last version", internal::kLastCalibrationSql},
      {"active now", internal::kLatestActivationSql},
      {"active at T", internal::kActiveAtSql},
  };
  for (bool analyzed : {false, true}) {
    if (analyzed) {
      RawDb raw(path_);
      ASSERT_EQ(raw.Exec("ANALYZE"), SQLITE_OK);
    }
    RawDb raw(path_);  // a fresh connection loads the statistics
    for (const auto& q : queries) {
      SCOPED_TRACE(std::string(q.name) + (analyzed ? " (analyzed)" : ""));
      const std::vector<std::string> plan = ExplainQueryPlan(raw.get(), q.sql);
      ASSERT_FALSE(plan.empty());
      std::string all;
      for (const std::string& line : plan) all += line + "\n";
      for (const std::string& line : plan) {
        // Any SCAN (even "USING INDEX") would visit the whole table.
        EXPECT_EQ(line.rfind("SCAN", 0), std::string::npos) << all;
        EXPECT_EQ(line.find("TEMP B-TREE"), std::string::npos) << all;
      }
      EXPECT_NE(all.find("SEARCH"), std::string::npos) << all;
    }
  }
}

// The virtual-machine steps SQLite takes to run `sql` once with ?1 = cell,
// ?2 = session (a count of the work that does not depend on the machine),
// and the point count (column 16) it read.
int SessionSelectSteps(sqlite3* db, const char* sql, const char* cell, int64_t session,
                       int64_t* point_count) {
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &st, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  sqlite3_bind_text(st, 1, cell, -1, SQLITE_TRANSIENT);
  sqlite3_bind_int64(st, 2, session);
  EXPECT_EQ(sqlite3_step(st), SQLITE_ROW) << sqlite3_errmsg(db);
  *point_count = sqlite3_column_int64(st, 16);
  const int steps = sqlite3_stmt_status(st, SQLITE_STMTSTATUS_VM_STEP, 0);
  sqlite3_finalize(st);
  return steps;
}

// Every AddPoints reads its session (state, point count) first, so that read
// must cost the same for a session of 3 points and one of 3,000: a count(*)
// over the session's points made every AddPoints slower as the session grew.
TEST_F(SqliteStoreTest, ReadingASessionDoesNotGrowWithItsPoints) {
  MakeCellWithPoints("small", 3);
  MakeCellWithPoints("large", 3);
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(
        store_->AddPoints("large", 1, "big" + std::to_string(i), MakePoints(999), "alice", "peer")
            .ok());
  }
  RawDb raw(path_);
  int64_t small_count = 0, large_count = 0;
  const int small_steps =
      SessionSelectSteps(raw.get(), internal::kSelectSessionSql, "small", 1, &small_count);
  const int large_steps =
      SessionSelectSteps(raw.get(), internal::kSelectSessionSql, "large", 1, &large_count);
  EXPECT_EQ(small_count, 3);
  EXPECT_EQ(large_count, 3000);
  EXPECT_GT(small_steps, 0);
  EXPECT_EQ(large_steps, small_steps) << "reading a session of 3,000 points took " << large_steps
                                      << " steps, one of 3 took " << small_steps;
}

// (StoreTest is instantiated on both engines in store_test.cc.)

}  // namespace
}  // namespace handclasp::db
