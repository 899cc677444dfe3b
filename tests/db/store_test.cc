// Store contract tests: cells, sessions, points and calibration versions.
// The history, states and concurrency: store_history_test.cc.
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

#include "tests/db/store_fixture.h"
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

TEST_P(StoreTest, CellsCreateGetAndRefuseDuplicatesAndBadIds) {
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

  EXPECT_EQ(store_->CreateCell(MakeCell("weld-1")).status().code(), StatusCode::kAlreadyExists);
  for (const char* bad : {"", "Weld", "1abc", "a_b", "abc-", "cells/x"}) {
    EXPECT_EQ(store_->CreateCell(MakeCell(bad)).status().code(), StatusCode::kInvalidArgument)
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

TEST_P(StoreTest, ListCellsPagesInIdOrder) {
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

TEST_P(StoreTest, SessionsCopyTheCellSetupAndCloseOnce) {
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
  EXPECT_EQ(store_->CloseSession("c1", 1, "bob").status().code(), StatusCode::kFailedPrecondition);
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

TEST_P(StoreTest, SessionOfAMissingCellFailsCleanly) {
  Session s;
  s.cell_id = "ghost";
  StatusOr<Session> made = store_->CreateSession(s);
  EXPECT_EQ(made.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(made.status().message(), "cells/ghost does not exist");
  EXPECT_EQ(store_->GetSession("ghost", 1).status().code(), StatusCode::kNotFound);
  // And the foreign key holds behind the store's back too.
  const RawOutcome raw = RawExec(
      "INSERT INTO sessions (cell_id, id, state, mount1, "
      "mount2, tool1_x, tool1_y, tool1_z, tool2_x, tool2_y, "
      "tool2_z, opened_by, open_time) VALUES ('ghost', 1, 1, "
      "'floor', 'floor', 0, 0, 0, 0, 0, 0, 'x', 1)");
  EXPECT_TRUE(raw.refused) << raw.message;
  EXPECT_NE(raw.lower().find("foreign key"), std::string::npos) << raw.message;
}

// --- points ------------------------------------------------------------------

TEST_P(StoreTest, AddPointsIsExactlyOncePerRequestId) {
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
      store_->AddPoints("c1", 1, "batch-7", MakePoints(2, 0.5), "cellpc", "p").status().code(),
      StatusCode::kInvalidArgument);

  // The same request_id in another session is another request.
  Session s2;
  s2.cell_id = "c1";
  ASSERT_TRUE(store_->CreateSession(s2).ok());
  StatusOr<AddPointsResult> elsewhere = store_->AddPoints("c1", 2, "batch-7", batch, "cellpc", "p");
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

TEST_P(StoreTest, ConcurrentRetriesLandOnce) {
  MakeCellWithPoints("c1", 1);
  // Two threads on one store, plus a second store (another process's view)
  // on the same file: BEGIN IMMEDIATE serialises them all.
  StatusOr<std::unique_ptr<Store>> second = OpenAnother();
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  Store* stores[] = {store_.get(), second->get(), store_.get(), second->get()};
  for (int round = 0; round < 20; ++round) {
    const std::string request = "retry-" + std::to_string(round);
    const std::vector<NewPoint> batch = MakePoints(4, round);
    std::vector<StatusOr<AddPointsResult>> results(
        4, StatusOr<AddPointsResult>(InternalError("unset")));
    std::vector<std::thread> threads;
    threads.reserve(4);
    for (int t = 0; t < 4; ++t) {
      threads.emplace_back(
          [&, t] { results[t] = stores[t]->AddPoints("c1", 1, request, batch, "cellpc", "p"); });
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

TEST_P(StoreTest, AddPointsValidatesBeforeWriting) {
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
      store_->AddPoints("c1", 1, std::string(129, 'r'), MakePoints(1), "a", "p").status().code(),
      StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->AddPoints("c1", 7, "x", MakePoints(1), "a", "p").status().code(),
            StatusCode::kNotFound);
  EXPECT_EQ(store_->AddPoints("zz", 1, "x", MakePoints(1), "a", "p").status().code(),
            StatusCode::kNotFound);
  // Nothing was written by the failures, and "x" is still unused.
  EXPECT_EQ(store_->GetSession("c1", 1)->point_count, 1);
  StatusOr<AddPointsResult> ok = store_->AddPoints("c1", 1, "x", MakePoints(1), "a", "p");
  ASSERT_TRUE(ok.ok());
  EXPECT_FALSE(ok->replayed);
}

TEST_P(StoreTest, ExcludePointIsOneWayAndPointsPage) {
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
  EXPECT_EQ(store_->ExcludePoint("c1", 1, 99, "x", "bob").status().code(), StatusCode::kNotFound);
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
  EXPECT_EQ(flags, (std::vector<bool>{false, false, true, false, false, false, false}));
  // A token of one session's list is not valid for another's.
  StatusOr<Page<Point>> page = store_->ListPoints("c1", 1, 3, "");
  ASSERT_TRUE(page.ok());
  EXPECT_EQ(store_->ListPoints("c1", 2, 3, page->next_page_token).status().code(),
            StatusCode::kInvalidArgument);
}

// --- calibrations: constraints
// -------------------------------------------------

TEST_P(StoreTest, InsertCalibrationAllocatesVersionsPerCellAndValidates) {
  MakeCellWithPoints("c1", 5);
  MakeCellWithPoints("c2", 5);
  clock_.Set(10'000);
  StatusOr<Calibration> v1 = store_->InsertCalibration(MakeCalibration("c1", 1, {1, 2, 3}));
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

  auto code_of = [&](const Calibration& c) { return store_->InsertCalibration(c).status().code(); };
  EXPECT_EQ(code_of(MakeCalibration("zz", 1, {1})), StatusCode::kNotFound);
  EXPECT_EQ(code_of(MakeCalibration("c1", 9, {1})), StatusCode::kNotFound);
  EXPECT_EQ(code_of(MakeCalibration("c1", 1, {1, 6})), StatusCode::kFailedPrecondition);
  EXPECT_EQ(code_of(MakeCalibration("c1", 1, {1, 1})), StatusCode::kInvalidArgument);
  EXPECT_EQ(code_of(MakeCalibration("c1", std::nullopt, {1})), StatusCode::kInvalidArgument);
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

TEST_F(SqliteStoreTest, VersionIsUniquePerCellEvenBehindTheStoresBack) {
  MakeCellWithPoints("c1", 3);
  ASSERT_EQ(Insert("c1"), 1);
  RawDb raw(path_);
  const std::string copy =
      "INSERT INTO calibrations SELECT cell_id, %V, session_id, r11, r12, "
      "r13, r21, r22, r23, r31, r32, r33, tx, ty, tz, qw, qx, qy, qz, "
      "euler_z1_deg, euler_y_deg, euler_z2_deg, model, estimator, options, "
      "point_ids, point_count, point_set_sha256, residuals, uncertainty, "
      "diagnostics, solver_summary, author, create_time, label, tool_offsets "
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

HANDCLASP_BOTH_ENGINES(StoreTest);

}  // namespace
}  // namespace handclasp::db
