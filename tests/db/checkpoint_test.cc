// WAL checkpoints off the request path (db/sqlite_checkpointer.h): no write's
// COMMIT runs a checkpoint, and the background thread keeps the WAL near its
// threshold. The WAL file's size tells the two apart: SQLite's automatic
// checkpoint (inside the COMMIT that passes 1000 pages) restarts the WAL, so
// its file stays near 1000 pages plus one transaction; with checkpoints off
// it holds every page written.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>

#include "db/store.h"
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

using testing::MakeCell;
using testing::MakePoints;
using testing::RawDb;
using testing::TempDir;

constexpr int kBatches = 120;
constexpr int kPointsPerBatch = 5000;
constexpr int kSessions = 6;  // a session holds at most 100,000 points

class WalCheckpointTest : public ::testing::Test {
 protected:
  std::unique_ptr<Store> Open(int checkpoint_pages) {
    SqliteOptions options;
    options.checkpoint_pages = checkpoint_pages;
    StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path_, options);
    EXPECT_TRUE(opened.ok()) << opened.status().ToString();
    return opened.ok() ? std::move(*opened) : nullptr;
  }
  // Writes kBatches batches of points over kSessions sessions (about 13,000
  // WAL pages in all), one right after the other.
  void Write(Store& store) {
    ASSERT_TRUE(store.CreateCell(MakeCell("c1")).ok());
    for (int s = 0; s < kSessions; ++s) {
      Session session;
      session.cell_id = "c1";
      session.opened_by = "alice";
      ASSERT_TRUE(store.CreateSession(session).ok());
    }
    for (int b = 0; b < kBatches; ++b) {
      const Status added = store
                               .AddPoints("c1", 1 + b % kSessions, "r" + std::to_string(b),
                                          MakePoints(kPointsPerBatch, b), "alice", "peer")
                               .status();
      ASSERT_TRUE(added.ok()) << added.ToString();
    }
  }
  int64_t WalPages() {
    const std::filesystem::path wal = path_ + "-wal";
    if (!std::filesystem::exists(wal)) return 0;
    RawDb raw(path_);
    return static_cast<int64_t>(std::filesystem::file_size(wal)) / raw.Int("PRAGMA page_size");
  }

  TempDir dir_;
  std::string path_ = dir_.File("handclasp.db");
};

TEST_F(WalCheckpointTest, NoCommitCheckpointsTheWal) {
  std::unique_ptr<Store> store = Open(0);  // the background thread never runs
  ASSERT_NE(store, nullptr);
  Write(*store);
  const int64_t pages = WalPages();
  std::printf("WAL after %d batches with checkpoints off: %lld pages\n", kBatches,
              static_cast<long long>(pages));
  EXPECT_GT(pages, 10000) << "a COMMIT checkpointed and restarted the WAL";
  EXPECT_EQ(store->GetWriteStats().checkpoints, 0);
}

TEST_F(WalCheckpointTest, TheBackgroundThreadKeepsTheWalNearItsThreshold) {
  std::unique_ptr<Store> store = Open(1000);
  ASSERT_NE(store, nullptr);
  Write(*store);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (store->GetWriteStats().checkpoints == 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const WriteStats stats = store->GetWriteStats();
  const int64_t pages = WalPages();
  std::printf("WAL after %d batches with background checkpoints: %lld pages, %lld checkpoints\n",
              kBatches, static_cast<long long>(pages), static_cast<long long>(stats.checkpoints));
  EXPECT_GE(stats.checkpoints, 1);
  // At most the catch-up size (sqlite_checkpointer.h) and what was written
  // while that checkpoint waited, far below the 13,000 pages written.
  EXPECT_LT(pages, 6000);
  size_t stored = 0;
  for (int s = 1; s <= kSessions; ++s) {
    StatusOr<std::vector<Point>> points = store->GetAllPoints("c1", s);
    ASSERT_TRUE(points.ok()) << points.status().ToString();
    stored += points->size();
  }
  EXPECT_EQ(stored, static_cast<size_t>(kBatches * kPointsPerBatch));
}

}  // namespace
}  // namespace handclasp::db
