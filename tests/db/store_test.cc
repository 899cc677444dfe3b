// The store through its interface (and, for immutability, behind its back):
// constraints, exactly-once points, state derivation, "active at T" at its
// boundaries, paging, reopening, query plans.
#include "db/store.h"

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
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

using testing::FakeClock;
using testing::MakeCalibration;
using testing::MakeCell;
using testing::MakePoints;
using testing::RawDb;
using testing::TempDir;

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = dir_.File("handclasp.db");
    Open();
  }
  void Open() {
    store_.reset();
    SqliteOptions options;
    options.clock_us = clock_.Fn();
    StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path_, options);
    ASSERT_TRUE(opened.ok()) << opened.status().ToString();
    store_ = std::move(*opened);
  }
  // A cell with one open session holding `n` points.
  void MakeCellWithPoints(const std::string& cell, int n) {
    ASSERT_TRUE(store_->CreateCell(MakeCell(cell)).ok());
    Session s;
    s.cell_id = cell;
    s.opened_by = "alice";
    StatusOr<Session> session = store_->CreateSession(s);
    ASSERT_TRUE(session.ok()) << session.status().ToString();
    ASSERT_EQ(session->id, 1);
    ASSERT_TRUE(
        store_->AddPoints(cell, 1, "r0", MakePoints(n), "alice", "peer").ok());
  }
  int64_t Insert(const std::string& cell) {
    StatusOr<Calibration> c =
        store_->InsertCalibration(MakeCalibration(cell, 1, {1, 2, 3}));
    EXPECT_TRUE(c.ok()) << c.status().ToString();
    return c.ok() ? c->version : -1;
  }
  CalibrationState StateOf(const std::string& cell, int64_t version) {
    StatusOr<Calibration> c = store_->GetCalibration(cell, version);
    EXPECT_TRUE(c.ok()) << c.status().ToString();
    return c.ok() ? c->state : CalibrationState::kCandidate;
  }

  TempDir dir_;
  std::string path_;
  FakeClock clock_;
  std::unique_ptr<Store> store_;
};

// --- cells -------------------------------------------------------------------

TEST_F(StoreTest, CellsCreateGetAndRefuseDuplicatesAndBadIds) {
  clock_.Set(42);
  StatusOr<Cell> made = store_->CreateCell(MakeCell("weld-1"));
  ASSERT_TRUE(made.ok()) << made.status().ToString();
  EXPECT_EQ(made->create_time_us, 42);
  StatusOr<Cell> got = store_->GetCell("weld-1");
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->robot1.model, "ABB IRB 6700");
  EXPECT_EQ(got->robot2.mount, "wall");
  EXPECT_EQ(got->robot2.tool_offset_mm[2], 200.0);
  EXPECT_EQ(got->created_by, "alice");

  EXPECT_EQ(store_->CreateCell(MakeCell("weld-1")).status().code(),
            StatusCode::kAlreadyExists);
  for (const char* bad : {"", "Weld", "1abc", "a_b", "abc-", "cells/x"}) {
    EXPECT_EQ(store_->CreateCell(MakeCell(bad)).status().code(),
              StatusCode::kInvalidArgument)
        << bad;
  }
  Cell no_mount = MakeCell("m");
  no_mount.robot2.mount = "";
  EXPECT_EQ(store_->CreateCell(no_mount).status().code(), StatusCode::kInvalidArgument);
  Cell nan = MakeCell("n");
  nan.robot1.tool_offset_mm[1] = std::nan("");
  EXPECT_EQ(store_->CreateCell(nan).status().code(), StatusCode::kInvalidArgument);
  StatusOr<Cell> missing = store_->GetCell("nope");
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(missing.status().message(), "cells/nope does not exist");
}

TEST_F(StoreTest, ListCellsPagesInIdOrder) {
  for (const char* id : {"e", "b", "d", "a", "c"}) {
    ASSERT_TRUE(store_->CreateCell(MakeCell(id)).ok());
  }
  std::vector<std::string> seen;
  std::string token;
  int pages = 0;
  do {
    StatusOr<Page<Cell>> page = store_->ListCells(2, token);
    ASSERT_TRUE(page.ok()) << page.status().ToString();
    for (const Cell& c : page->items) seen.push_back(c.id);
    token = page->next_page_token;
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(pages, 3);
  EXPECT_EQ(seen, (std::vector<std::string>{"a", "b", "c", "d", "e"}));
  EXPECT_EQ(store_->ListCells(-1, "").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->ListCells(2, "zz").status().code(), StatusCode::kInvalidArgument);
  // Exactly a full page: no token, since nothing follows.
  StatusOr<Page<Cell>> all = store_->ListCells(5, "");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->items.size(), 5u);
  EXPECT_TRUE(all->next_page_token.empty());
}

// --- sessions ----------------------------------------------------------------

TEST_F(StoreTest, SessionsCopyTheCellSetupAndCloseOnce) {
  ASSERT_TRUE(store_->CreateCell(MakeCell("c1")).ok());
  Session s;
  s.cell_id = "c1";
  s.opened_by = "alice";
  s.description = "after crash";
  s.mount2 = "tilted:30";
  s.tool_offset2_mm = {1, 2, 3};
  clock_.Set(5000);
  StatusOr<Session> made = store_->CreateSession(s);
  ASSERT_TRUE(made.ok()) << made.status().ToString();
  EXPECT_EQ(made->id, 1);
  EXPECT_EQ(made->state, SessionState::kOpen);
  EXPECT_EQ(made->mount1, "floor");  // copied from the cell
  EXPECT_EQ(made->tool_offset1_mm[2], 150.0);
  EXPECT_EQ(made->mount2, "tilted:30");  // as given
  EXPECT_EQ(made->tool_offset2_mm[1], 2.0);
  EXPECT_EQ(made->open_time_us, 5000);
  EXPECT_FALSE(made->close_time_us.has_value());
  EXPECT_EQ(made->description, "after crash");
  EXPECT_EQ(store_->CreateSession(s)->id, 2);

  clock_.Set(6000);
  StatusOr<Session> closed = store_->CloseSession("c1", 1, "bob");
  ASSERT_TRUE(closed.ok()) << closed.status().ToString();
  EXPECT_EQ(closed->state, SessionState::kClosed);
  EXPECT_EQ(closed->close_time_us, 6000);
  EXPECT_EQ(closed->closed_by, "bob");
  EXPECT_EQ(store_->CloseSession("c1", 1, "bob").status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->CloseSession("c1", 9, "bob").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->AddPoints("c1", 1, "r", MakePoints(1), "a", "p").status().code(),
            StatusCode::kFailedPrecondition);

  StatusOr<Page<Session>> list = store_->ListSessions("c1", 1, "");
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->items.size(), 1u);
  EXPECT_EQ(list->items[0].id, 2);  // newest first
  list = store_->ListSessions("c1", 1, list->next_page_token);
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->items.size(), 1u);
  EXPECT_EQ(list->items[0].id, 1);
  EXPECT_TRUE(list->next_page_token.empty());
  EXPECT_EQ(store_->ListSessions("zz", 1, "").status().code(), StatusCode::kNotFound);
}

TEST_F(StoreTest, SessionOfAMissingCellFailsCleanly) {
  Session s;
  s.cell_id = "ghost";
  StatusOr<Session> made = store_->CreateSession(s);
  EXPECT_EQ(made.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(made.status().message(), "cells/ghost does not exist");
  EXPECT_EQ(store_->GetSession("ghost", 1).status().code(), StatusCode::kNotFound);
  // And the foreign key holds behind the store's back too.
  RawDb raw(path_);
  EXPECT_EQ(raw.Exec("INSERT INTO sessions (cell_id, id, state, mount1, "
                     "mount2, tool1_x, tool1_y, tool1_z, tool2_x, tool2_y, "
                     "tool2_z, opened_by, open_time) VALUES ('ghost', 1, 1, "
                     "'floor', 'floor', 0, 0, 0, 0, 0, 0, 'x', 1)"),
            SQLITE_CONSTRAINT_FOREIGNKEY);
}

// --- points ------------------------------------------------------------------

TEST_F(StoreTest, AddPointsIsExactlyOncePerRequestId) {
  MakeCellWithPoints("c1", 2);  // ids 1, 2 under request "r0"
  std::vector<NewPoint> batch = MakePoints(3, 0.5);
  batch[1].raw_pose1_json = R"({"convention":"kuka","values":[1,2,3,4,5,6]})";
  StatusOr<AddPointsResult> first =
      store_->AddPoints("c1", 1, "batch-7", batch, "cellpc", "ipv4:10.1.1.1");
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_FALSE(first->replayed);
  EXPECT_EQ(first->point_ids, (std::vector<int64_t>{3, 4, 5}));

  StatusOr<AddPointsResult> retry =
      store_->AddPoints("c1", 1, "batch-7", batch, "cellpc", "ipv4:10.1.1.1");
  ASSERT_TRUE(retry.ok()) << retry.status().ToString();
  EXPECT_TRUE(retry->replayed);
  EXPECT_EQ(retry->point_ids, first->point_ids);
  EXPECT_EQ(store_->GetSession("c1", 1)->point_count, 5);

  // Same id, different content: a client bug, refused.
  std::vector<NewPoint> other = batch;
  other[2].p2_mm[0] += 1e-9;
  EXPECT_EQ(store_->AddPoints("c1", 1, "batch-7", other, "cellpc", "p").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      store_->AddPoints("c1", 1, "batch-7", MakePoints(2, 0.5), "cellpc", "p")
          .status().code(),
      StatusCode::kInvalidArgument);

  // The same request_id in another session is another request.
  Session s2;
  s2.cell_id = "c1";
  ASSERT_TRUE(store_->CreateSession(s2).ok());
  StatusOr<AddPointsResult> elsewhere =
      store_->AddPoints("c1", 2, "batch-7", batch, "cellpc", "p");
  ASSERT_TRUE(elsewhere.ok());
  EXPECT_FALSE(elsewhere->replayed);
  EXPECT_EQ(elsewhere->point_ids, (std::vector<int64_t>{1, 2, 3}));

  // A retry that arrives after the session was closed still lands once.
  ASSERT_TRUE(store_->CloseSession("c1", 1, "alice").ok());
  retry = store_->AddPoints("c1", 1, "batch-7", batch, "cellpc", "p");
  ASSERT_TRUE(retry.ok()) << retry.status().ToString();
  EXPECT_TRUE(retry->replayed);

  // Without a request_id there is no deduplication.
  ASSERT_TRUE(store_->AddPoints("c1", 2, "", batch, "a", "p").ok());
  ASSERT_TRUE(store_->AddPoints("c1", 2, "", batch, "a", "p").ok());
  EXPECT_EQ(store_->GetSession("c1", 2)->point_count, 9);

  StatusOr<std::vector<Point>> points = store_->GetAllPoints("c1", 1);
  ASSERT_TRUE(points.ok());
  ASSERT_EQ(points->size(), 5u);
  const Point& p4 = (*points)[3];
  EXPECT_EQ(p4.id, 4);
  EXPECT_EQ(p4.request_id, "batch-7");
  EXPECT_EQ(p4.actor, "cellpc");
  EXPECT_EQ(p4.source, "ipv4:10.1.1.1");
  EXPECT_EQ(p4.raw_pose1_json, batch[1].raw_pose1_json);
  EXPECT_EQ(p4.p1_mm, batch[1].p1_mm);
  EXPECT_EQ(p4.p2_mm, batch[1].p2_mm);
}

TEST_F(StoreTest, ConcurrentRetriesLandOnce) {
  MakeCellWithPoints("c1", 1);
  // Two threads on one store, plus a second store (another process's view)
  // on the same file: BEGIN IMMEDIATE serialises them all.
  SqliteOptions options;
  options.clock_us = clock_.Fn();
  StatusOr<std::unique_ptr<Store>> second = Store::OpenSqlite(path_, options);
  ASSERT_TRUE(second.ok());
  Store* stores[] = {store_.get(), second->get(), store_.get(), second->get()};
  for (int round = 0; round < 20; ++round) {
    const std::string request = "retry-" + std::to_string(round);
    const std::vector<NewPoint> batch = MakePoints(4, round);
    std::vector<StatusOr<AddPointsResult>> results(
        4, StatusOr<AddPointsResult>(InternalError("unset")));
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t) {
      threads.emplace_back([&, t] {
        results[t] =
            stores[t]->AddPoints("c1", 1, request, batch, "cellpc", "p");
      });
    }
    for (std::thread& t : threads) t.join();
    int fresh = 0;
    for (const auto& r : results) {
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      EXPECT_EQ(r->point_ids, results[0]->point_ids);
      fresh += r->replayed ? 0 : 1;
    }
    EXPECT_EQ(fresh, 1) << request;
  }
  EXPECT_EQ(store_->GetSession("c1", 1)->point_count, 1 + 20 * 4);
}

TEST_F(StoreTest, AddPointsValidatesBeforeWriting) {
  MakeCellWithPoints("c1", 1);
  std::vector<NewPoint> nan = MakePoints(3);
  nan[2].p2_mm[1] = std::numeric_limits<double>::infinity();
  StatusOr<AddPointsResult> r = store_->AddPoints("c1", 1, "x", nan, "a", "p");
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("points[2].p2_mm[1]"), std::string::npos);
  std::vector<NewPoint> bad_json = MakePoints(1);
  bad_json[0].raw_pose2_json = "{not json";
  EXPECT_EQ(store_->AddPoints("c1", 1, "x", bad_json, "a", "p").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->AddPoints("c1", 1, "x", {}, "a", "p").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      store_->AddPoints("c1", 1, std::string(129, 'r'), MakePoints(1), "a", "p")
          .status().code(),
      StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->AddPoints("c1", 7, "x", MakePoints(1), "a", "p").status().code(),
            StatusCode::kNotFound);
  EXPECT_EQ(store_->AddPoints("zz", 1, "x", MakePoints(1), "a", "p").status().code(),
            StatusCode::kNotFound);
  // Nothing was written by the failures, and "x" is still unused.
  EXPECT_EQ(store_->GetSession("c1", 1)->point_count, 1);
  StatusOr<AddPointsResult> ok =
      store_->AddPoints("c1", 1, "x", MakePoints(1), "a", "p");
  ASSERT_TRUE(ok.ok());
  EXPECT_FALSE(ok->replayed);
}

TEST_F(StoreTest, ExcludePointIsOneWayAndPointsPage) {
  MakeCellWithPoints("c1", 7);
  clock_.Set(777);
  StatusOr<Point> excluded = store_->ExcludePoint("c1", 1, 3, "outlier", "bob");
  ASSERT_TRUE(excluded.ok()) << excluded.status().ToString();
  EXPECT_TRUE(excluded->excluded);
  EXPECT_EQ(excluded->exclusion_reason, "outlier");
  EXPECT_EQ(excluded->excluded_by, "bob");
  EXPECT_EQ(excluded->exclusion_time_us, 777);
  EXPECT_EQ(store_->ExcludePoint("c1", 1, 3, "again", "bob").status().code(),
            StatusCode::kAlreadyExists);
  EXPECT_EQ(store_->ExcludePoint("c1", 1, 99, "x", "bob").status().code(),
            StatusCode::kNotFound);
  EXPECT_EQ(store_->GetSession("c1", 1)->excluded_count, 1);

  std::vector<int64_t> ids;
  std::vector<bool> flags;
  std::string token;
  do {
    StatusOr<Page<Point>> page = store_->ListPoints("c1", 1, 3, token);
    ASSERT_TRUE(page.ok()) << page.status().ToString();
    EXPECT_LE(page->items.size(), 3u);
    for (const Point& p : page->items) {
      ids.push_back(p.id);
      flags.push_back(p.excluded);
    }
    token = page->next_page_token;
  } while (!token.empty());
  EXPECT_EQ(ids, (std::vector<int64_t>{1, 2, 3, 4, 5, 6, 7}));
  EXPECT_EQ(flags, (std::vector<bool>{false, false, true, false, false, false,
                                      false}));
  // A token of one session's list is not valid for another's.
  StatusOr<Page<Point>> page = store_->ListPoints("c1", 1, 3, "");
  ASSERT_TRUE(page.ok());
  EXPECT_EQ(store_->ListPoints("c1", 2, 3, page->next_page_token).status().code(),
            StatusCode::kInvalidArgument);
}

// --- calibrations: constraints
// -------------------------------------------------

TEST_F(StoreTest, InsertCalibrationAllocatesVersionsPerCellAndValidates) {
  MakeCellWithPoints("c1", 5);
  MakeCellWithPoints("c2", 5);
  clock_.Set(10'000);
  StatusOr<Calibration> v1 =
      store_->InsertCalibration(MakeCalibration("c1", 1, {1, 2, 3}));
  ASSERT_TRUE(v1.ok()) << v1.status().ToString();
  EXPECT_EQ(v1->version, 1);
  EXPECT_EQ(v1->state, CalibrationState::kCandidate);
  EXPECT_EQ(v1->create_time_us, 10'000);
  EXPECT_EQ(v1->point_ids, (std::vector<int64_t>{1, 2, 3}));
  EXPECT_EQ(v1->b1_t_b2_mm[0], 1000.5);
  EXPECT_EQ(v1->quaternion_wxyz[3], 0.7071067811865476);
  EXPECT_EQ(v1->options_json, R"({"robust":false})");
  EXPECT_EQ(v1->uncertainty_json, R"({"t95_mm":[0.1,0.1,0.2]})");
  EXPECT_EQ(Insert("c1"), 2);
  EXPECT_EQ(Insert("c2"), 1);  // versions count per cell
  EXPECT_EQ(Insert("c1"), 3);

  // An imported result has no session and no points.
  Calibration imported = MakeCalibration("c1", std::nullopt, {});
  imported.residuals_json = "";
  StatusOr<Calibration> v4 = store_->InsertCalibration(imported);
  ASSERT_TRUE(v4.ok()) << v4.status().ToString();
  EXPECT_FALSE(v4->session_id.has_value());
  EXPECT_EQ(v4->residuals_json, "");

  auto code_of = [&](Calibration c) {
    return store_->InsertCalibration(c).status().code();
  };
  EXPECT_EQ(code_of(MakeCalibration("zz", 1, {1})), StatusCode::kNotFound);
  EXPECT_EQ(code_of(MakeCalibration("c1", 9, {1})), StatusCode::kNotFound);
  EXPECT_EQ(code_of(MakeCalibration("c1", 1, {1, 6})),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(code_of(MakeCalibration("c1", 1, {1, 1})),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(code_of(MakeCalibration("c1", std::nullopt, {1})),
            StatusCode::kInvalidArgument);
  Calibration bad = MakeCalibration("c1", 1, {1});
  bad.point_set_sha256 = "ABC";
  EXPECT_EQ(code_of(bad), StatusCode::kInvalidArgument);
  bad = MakeCalibration("c1", 1, {1});
  bad.b1_R_b2[4] = std::nan("");
  EXPECT_EQ(code_of(bad), StatusCode::kInvalidArgument);
  bad = MakeCalibration("c1", 1, {1});
  bad.diagnostics_json = "{";
  StatusOr<Calibration> r = store_->InsertCalibration(bad);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(r.status().message(), "diagnostics_json is not valid JSON");
  bad = MakeCalibration("c1", 1, {1});
  bad.estimator = "";
  EXPECT_EQ(code_of(bad), StatusCode::kInvalidArgument);
  // None of the failures used up a version.
  EXPECT_EQ(Insert("c1"), 5);
  EXPECT_EQ(store_->GetCalibration("c1", 6).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->GetCalibration("zz", 1).status().code(), StatusCode::kNotFound);
}

TEST_F(StoreTest, VersionIsUniquePerCellEvenBehindTheStoresBack) {
  MakeCellWithPoints("c1", 3);
  ASSERT_EQ(Insert("c1"), 1);
  RawDb raw(path_);
  const std::string copy =
      "INSERT INTO calibrations SELECT cell_id, %V, session_id, r11, r12, "
      "r13, r21, r22, r23, r31, r32, r33, tx, ty, tz, qw, qx, qy, qz, "
      "euler_z1_deg, euler_y_deg, euler_z2_deg, model, estimator, options, "
      "point_ids, point_count, point_set_sha256, residuals, uncertainty, "
      "diagnostics, solver_summary, author, create_time, label "
      "FROM calibrations WHERE version = 1";
  auto with_version = [&](const char* v) {
    std::string sql = copy;
    sql.replace(sql.find("%V"), 2, v);
    return raw.Exec(sql);
  };
  // A second version 1, and a gap (version 3 before 2), both refused.
  EXPECT_EQ(with_version("1"), SQLITE_CONSTRAINT_TRIGGER) << raw.Message();
  EXPECT_EQ(with_version("3"), SQLITE_CONSTRAINT_TRIGGER) << raw.Message();
  EXPECT_EQ(with_version("2"), SQLITE_OK) << raw.Message();
}

// --- immutability
// ----------------------------------------------------------------

// The interface has no way to change or remove history.
template <typename T, typename = void>
struct HasUpdateCalibration : std::false_type {};
template <typename T>
struct HasUpdateCalibration<T, std::void_t<decltype(&T::UpdateCalibration)>>
    : std::true_type {};
template <typename T, typename = void>
struct HasDeleteCalibration : std::false_type {};
template <typename T>
struct HasDeleteCalibration<T, std::void_t<decltype(&T::DeleteCalibration)>>
    : std::true_type {};
template <typename T, typename = void>
struct HasDeleteActivation : std::false_type {};
template <typename T>
struct HasDeleteActivation<T, std::void_t<decltype(&T::DeleteActivation)>>
    : std::true_type {};
static_assert(!HasUpdateCalibration<Store>::value);
static_assert(!HasDeleteCalibration<Store>::value);
static_assert(!HasDeleteActivation<Store>::value);

TEST_F(StoreTest, HistoryCannotBeChangedEvenWithRawSql) {
  MakeCellWithPoints("c1", 3);
  ASSERT_EQ(Insert("c1"), 1);
  ASSERT_EQ(Insert("c1"), 2);
  ASSERT_TRUE(store_->Activate("c1", 1, "bob", "first").ok());
  ASSERT_TRUE(store_->Reject("c1", 2, "bob", "bad").ok());
  ASSERT_TRUE(store_->ExcludePoint("c1", 1, 2, "outlier", "bob").ok());
  ASSERT_TRUE(store_->CloseSession("c1", 1, "bob").ok());

  RawDb raw(path_);
  struct Attempt {
    const char* sql;
    const char* message;
  };
  const Attempt attempts[] = {
      {"UPDATE calibrations SET tx = 0 WHERE cell_id = 'c1'",
       "calibrations are immutable"},
      {"DELETE FROM calibrations", "calibrations are immutable"},
      {"DELETE FROM activations", "the activation log is append-only"},
      {"UPDATE activations SET version = 2", "append-only"},
      {"DELETE FROM rejections", "append-only"},
      {"UPDATE rejections SET reason = ''", "append-only"},
      {"UPDATE points SET p1_x = 0", "points are immutable"},
      {"DELETE FROM points", "never deleted"},
      {"DELETE FROM point_exclusions", "append-only"},
      {"DELETE FROM point_requests", "append-only"},
      {"UPDATE sessions SET state = 1, close_time = NULL",
       "only go from OPEN to CLOSED"},
      {"UPDATE sessions SET mount1 = 'wall'", "never changes"},
      {"DELETE FROM sessions", "never deleted"},
      {"DELETE FROM cells", "never deleted"},
      {"UPDATE cells SET id = 'c9'", "never change"},
      // Activation log rules hold at the SQL level too.
      {"INSERT INTO activations VALUES ('c1', 2, 2, 10, 'x', 'y', 1)",
       "rejected calibration cannot be activated"},
      {"INSERT INTO activations VALUES ('c1', 5, 1, 10, 'x', 'y', 1)",
       "seq and time order"},
  };
  for (const Attempt& a : attempts) {
    EXPECT_EQ(raw.Exec(a.sql), SQLITE_CONSTRAINT_TRIGGER) << a.sql;
    EXPECT_NE(raw.Message().find(a.message), std::string::npos)
        << a.sql << " -> " << raw.Message();
  }
  EXPECT_EQ(raw.Int("SELECT count(*) FROM calibrations"), 2);
  EXPECT_EQ(raw.Int("SELECT count(*) FROM activations"), 1);
  EXPECT_EQ(StateOf("c1", 1), CalibrationState::kActive);
  EXPECT_EQ(StateOf("c1", 2), CalibrationState::kRejected);
}

// --- state derivation
// ----------------------------------------------------------

TEST_F(StoreTest, StatesFollowTheActivationAndRejectionLogs) {
  MakeCellWithPoints("c1", 3);
  for (int i = 1; i <= 4; ++i) ASSERT_EQ(Insert("c1"), i);
  for (int v = 1; v <= 4; ++v) {
    EXPECT_EQ(StateOf("c1", v), CalibrationState::kCandidate);
  }
  EXPECT_EQ(store_->GetActiveCalibration("c1", {}).status().code(),
            StatusCode::kNotFound);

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

  EXPECT_EQ(store_->Activate("c1", 3, "bob", "x").status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->Reject("c1", 3, "bob", "x").status().code(),
            StatusCode::kAlreadyExists);
  EXPECT_EQ(store_->Reject("c1", 2, "bob", "x").status().code(),
            StatusCode::kFailedPrecondition);  // the active one
  EXPECT_EQ(store_->Activate("c1", 2, "bob", "x").status().code(),
            StatusCode::kAlreadyExists);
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
  EXPECT_EQ(store_->Activate("c1", 2, "bob", "x").status().code(),
            StatusCode::kFailedPrecondition);

  StatusOr<std::vector<ActivationEvent>> log =
      store_->ListActivations("c1", 0, 0);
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

TEST_F(StoreTest, ActiveAtTimeAtTheBoundaries) {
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
  EXPECT_EQ(store_->GetActiveCalibration("zz", t1).status().code(),
            StatusCode::kNotFound);
}

// --- history paging
// ----------------------------------------------------------------

TEST_F(StoreTest, ListCalibrationsNewestFirstWithFiltersAndTokens) {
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

  auto list_all = [&](const CalibrationFilter& filter, int page_size,
                      int* pages) {
    std::vector<int64_t> versions;
    std::string token;
    *pages = 0;
    do {
      StatusOr<Page<Calibration>> page =
          store_->ListCalibrations("c1", filter, page_size, token);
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
  EXPECT_EQ(list_all(window, 3, &pages),
            (std::vector<int64_t>{11, 10, 9, 8, 7, 6, 5}));
  EXPECT_EQ(pages, 3);
  window.since_us = 501;
  window.until_us = 1201;
  EXPECT_EQ(list_all(window, 100, &pages),
            (std::vector<int64_t>{12, 11, 10, 9, 8, 7, 6}));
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
  EXPECT_EQ(list_all(by_state, 4, &pages),
            (std::vector<int64_t>{9, 8, 7, 6, 5, 4, 3, 2, 1}));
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
  EXPECT_EQ(
      store_->ListCalibrations("c1", basic, 1, page->next_page_token).status().code(),
      StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->ListCalibrations("c1", {}, 1, "garbage").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->ListCalibrations("zz", {}, 1, "").status().code(),
            StatusCode::kNotFound);
  // Large page sizes are clamped, not refused.
  page = store_->ListCalibrations("c2", {}, 1'000'000, "");
  ASSERT_TRUE(page.ok());
  EXPECT_EQ(page->items.size(), 5u);
}

TEST_F(StoreTest, CreateTimesNeverGoBackwards) {
  MakeCellWithPoints("c1", 3);
  clock_.Set(5000);
  ASSERT_EQ(Insert("c1"), 1);
  clock_.Set(4000);  // NTP stepped the clock back
  StatusOr<Calibration> v2 =
      store_->InsertCalibration(MakeCalibration("c1", 1, {1}));
  ASSERT_TRUE(v2.ok());
  EXPECT_EQ(v2->create_time_us, 5000);
}

// --- reopen
// ------------------------------------------------------------------------

TEST_F(StoreTest, ReopenKeepsEverything) {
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
  EXPECT_EQ(store_->GetActiveCalibration("c1", 9'000'000)->calibration.version,
            2);
  // The exactly-once record survives too.
  StatusOr<AddPointsResult> replay =
      store_->AddPoints("c1", 1, "r0", MakePoints(4), "alice", "peer");
  ASSERT_TRUE(replay.ok());
  EXPECT_TRUE(replay->replayed);
  EXPECT_EQ(Insert("c1"), 3);
}

// --- concurrency
// -------------------------------------------------------------------

TEST_F(StoreTest, ManyThreadsReadAndWriteConsistently) {
  MakeCellWithPoints("c1", 3);
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 25; ++i) {
        if (t % 2 == 0) {
          if (!store_->InsertCalibration(MakeCalibration("c1", 1, {1})).ok()) {
            ++failures;
          }
        } else {
          StatusOr<Page<Calibration>> page =
              store_->ListCalibrations("c1", {}, 5, "");
          if (!page.ok()) ++failures;
          if (page.ok() && !page->items.empty() &&
              page->items.front().version <
                  static_cast<int64_t>(page->items.size())) {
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

TEST_F(StoreTest, AWriterHeldElsewhereIsUnavailableNotAHang) {
  MakeCellWithPoints("c1", 3);
  SqliteOptions options;
  options.busy_timeout_ms = 50;
  options.clock_us = clock_.Fn();
  StatusOr<std::unique_ptr<Store>> impatient = Store::OpenSqlite(path_, options);
  ASSERT_TRUE(impatient.ok());
  RawDb raw(path_);
  ASSERT_EQ(raw.Exec("BEGIN IMMEDIATE"), SQLITE_OK);
  StatusOr<Calibration> r =
      (*impatient)->InsertCalibration(MakeCalibration("c1", 1, {1}));
  EXPECT_EQ(r.status().code(), StatusCode::kUnavailable) << r.status().ToString();
  EXPECT_EQ(r.status().engine_code() & 0xff, SQLITE_BUSY);
  // Readers are not blocked by a writer (WAL).
  EXPECT_TRUE((*impatient)->GetCell("c1").ok());
  ASSERT_EQ(raw.Exec("ROLLBACK"), SQLITE_OK);
  EXPECT_TRUE(
      (*impatient)->InsertCalibration(MakeCalibration("c1", 1, {1})).ok());
  EXPECT_TRUE((*impatient)->Ping().ok());
}

// --- query plans
// -------------------------------------------------------------------

// The "detail" lines of EXPLAIN QUERY PLAN for `sql`.
std::vector<std::string> ExplainQueryPlan(sqlite3* db, const char* sql) {
  std::vector<std::string> details;
  sqlite3_stmt* st = nullptr;
  const std::string explain = std::string("EXPLAIN QUERY PLAN ") + sql;
  EXPECT_EQ(sqlite3_prepare_v2(db, explain.c_str(), -1, &st, nullptr),
            SQLITE_OK)
      << sqlite3_errmsg(db);
  while (sqlite3_step(st) == SQLITE_ROW) {
    details.emplace_back(
        reinterpret_cast<const char*>(sqlite3_column_text(st, 3)));
  }
  sqlite3_finalize(st);
  return details;
}

TEST_F(StoreTest, HotQueriesUseIndexesNotScans) {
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

}  // namespace
}  // namespace handclasp::db
