// The StoreTest fixture: a fresh SQLite store in a temporary folder with a
// fake clock, shared by the store contract tests (store_test.cc,
// store_history_test.cc).
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "db/store.h"
#include "tests/db/test_util.h"

namespace handclasp::db {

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
    ASSERT_TRUE(store_->AddPoints(cell, 1, "r0", MakePoints(n), "alice", "peer").ok());
  }
  int64_t Insert(const std::string& cell) {
    StatusOr<Calibration> c = store_->InsertCalibration(MakeCalibration(cell, 1, {1, 2, 3}));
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

}  // namespace handclasp::db
