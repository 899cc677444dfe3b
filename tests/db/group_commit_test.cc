// Group commit in the SQLite engine (db/sqlite_store.h): concurrent writes
// share transactions, each write still succeeds or fails on its own, and
// nothing acknowledged is missing.
#include <gtest/gtest.h>

#include <atomic>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "db/sqlite_wal_buffer.h"
#include "tests/db/store_fixture.h"

namespace handclasp::db {
namespace {

constexpr int kWriters = 16;
constexpr int kWritesEach = 40;

class GroupCommitTest : public SqliteStoreTest {
 protected:
  // Cells w0..w15, each with session 1 open and session 2 closed.
  void MakeCells() {
    for (int w = 0; w < kWriters; ++w) {
      const std::string cell = "w" + std::to_string(w);
      ASSERT_TRUE(store_->CreateCell(MakeCell(cell)).ok());
      for (int s = 0; s < 2; ++s) {
        Session session;
        session.cell_id = cell;
        session.opened_by = "alice";
        ASSERT_TRUE(store_->CreateSession(session).ok());
      }
      ASSERT_TRUE(store_->CloseSession(cell, 2, "alice", "peer", {}).ok());
    }
  }
  // The ids of session 1's points of `cell`, in order.
  std::vector<int64_t> PointIds(const std::string& cell) {
    StatusOr<std::vector<Point>> points = store_->GetAllPoints(cell, 1);
    EXPECT_TRUE(points.ok()) << points.status().ToString();
    std::vector<int64_t> ids;
    if (points.ok()) {
      for (const Point& p : *points) ids.push_back(p.id);
    }
    return ids;
  }
  // Runs write(w, i) for i = 0..kWritesEach-1 on kWriters threads at once
  // (thread w writes to cell "w<w>"); the number of calls that returned false.
  int RunWriters(const std::function<bool(const std::string& cell, int i)>& write) {
    std::atomic<int> wrong{0};
    std::vector<std::thread> writers;
    writers.reserve(kWriters);
    for (int w = 0; w < kWriters; ++w) {
      writers.emplace_back([&, w] {
        const std::string cell = "w" + std::to_string(w);
        for (int i = 0; i < kWritesEach; ++i) {
          if (!write(cell, i)) ++wrong;
        }
      });
    }
    for (auto& t : writers) t.join();
    return wrong.load();
  }
};

// 16 writers on their own cells: every acknowledged point is stored once,
// numbered without gaps, and the writes shared transactions (fewer
// transactions than writes; without group commit they are equal).
TEST_F(GroupCommitTest, ConcurrentWritesShareTransactionsAndAllLand) {
  MakeCells();
  const WriteStats before = store_->GetWriteStats();
  const int failures = RunWriters([&](const std::string& cell, int i) {
    auto r = store_->AddPoints(cell, 1, cell + "-" + std::to_string(i), MakePoints(1, i), "alice",
                               "test", "peer");
    return r.ok() && r->point_ids.size() == 1;
  });
  EXPECT_EQ(failures, 0);

  const WriteStats after = store_->GetWriteStats();
  const int64_t writes = after.writes - before.writes;
  const int64_t transactions = after.transactions - before.transactions;
  EXPECT_EQ(writes, kWriters * kWritesEach);
  EXPECT_LT(transactions, writes) << "no two writes shared a transaction";
  EXPECT_GT(after.largest_group, 1);
  std::printf("%lld writes in %lld transactions (largest group %lld)\n",
              static_cast<long long>(writes), static_cast<long long>(transactions),
              static_cast<long long>(after.largest_group));

  for (int w = 0; w < kWriters; ++w) {
    const std::vector<int64_t> ids = PointIds("w" + std::to_string(w));
    ASSERT_EQ(ids.size(), static_cast<size_t>(kWritesEach));
    for (int i = 0; i < kWritesEach; ++i) EXPECT_EQ(ids[static_cast<size_t>(i)], i + 1);
  }
}

// Every other write fails (points for a closed session): each failing write
// gets its own FAILED_PRECONDITION and leaves nothing, while the good writes
// of the same groups are all stored, numbered without gaps. Reopening the file
// shows the same.
TEST_F(GroupCommitTest, AFailingWriteFailsAloneInItsGroup) {
  MakeCells();
  const int wrong = RunWriters([&](const std::string& cell, int i) {
    const bool bad = i % 2 == 1;
    auto r = store_->AddPoints(cell, bad ? 2 : 1, cell + "-" + std::to_string(i), MakePoints(1, i),
                               "alice", "test", "peer");
    return bad ? r.status().code() == StatusCode::kFailedPrecondition : r.ok();
  });
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(store_->GetWriteStats().largest_group, 1) << "no group had two writes";

  for (int pass = 0; pass < 2; ++pass) {
    SCOPED_TRACE(pass == 0 ? "open store" : "reopened");
    for (int w = 0; w < kWriters; ++w) {
      const std::string cell = "w" + std::to_string(w);
      const std::vector<int64_t> ids = PointIds(cell);
      ASSERT_EQ(ids.size(), static_cast<size_t>(kWritesEach / 2)) << cell;
      for (size_t i = 0; i < ids.size(); ++i) EXPECT_EQ(ids[i], static_cast<int64_t>(i) + 1);
      StatusOr<std::vector<Point>> closed = store_->GetAllPoints(cell, 2);
      ASSERT_TRUE(closed.ok());
      EXPECT_TRUE(closed->empty()) << cell;
    }
    Open();
  }
}

// The writer's WAL writes are gathered (db/sqlite_wal_buffer.h): a
// transaction that writes many frames reaches the file in a system call or
// two, not two per frame, and what it wrote is read back whole by a reader
// (another connection) right after the acknowledgement.
TEST_F(GroupCommitTest, ATransactionsWalFramesReachTheFileInOneWrite) {
  ASSERT_TRUE(store_->CreateCell(MakeCell("c1")).ok());
  Session session;
  session.cell_id = "c1";
  session.opened_by = "alice";
  ASSERT_TRUE(store_->CreateSession(session).ok());
  constexpr int kPoints = 400;  // a few dozen pages: header + page writes for each
  const internal::WalBufferCounts before = internal::GetWalBufferCounts();
  auto added = store_->AddPoints("c1", 1, "big", MakePoints(kPoints, 7), "alice", "test", "peer");
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  const internal::WalBufferCounts after = internal::GetWalBufferCounts();
  const long long requested = after.requested_writes - before.requested_writes;
  const long long system = after.system_writes - before.system_writes;
  std::printf("one %d-point AddPoints: SQLite asked for %lld WAL writes, %lld system calls\n",
              kPoints, requested, system);
  EXPECT_GE(requested, 20) << "the writer's WAL does not go through the gathering VFS";
  EXPECT_LE(system, 2);
  StatusOr<std::vector<Point>> stored = store_->GetAllPoints("c1", 1);
  ASSERT_TRUE(stored.ok()) << stored.status().ToString();
  EXPECT_EQ(stored->size(), static_cast<size_t>(kPoints));
}

}  // namespace
}  // namespace handclasp::db
