// The store contract fixtures, shared by the contract tests (store_test.cc,
// store_history_test.cc, request_log_test.cc, audit_test.cc):
//
//   StoreTest        parameterised by the engine: every test runs against
//                    SQLite (a fresh file in a temporary folder) and against
//                    PostgreSQL (a fresh database in the throw-away test
//                    cluster, tests/db/pg_test_db.h), with a fake clock
//   SqliteStoreTest  the same fixture on SQLite only, for what is specific
//                    to that engine (query plans, SQLite's lock)
//
// Raw SQL "behind the store's back" (RawExec, RawInt) goes to the engine's
// own database through a connection of its own, as another program would.
#pragma once

#include <gtest/gtest.h>

#include <cctype>
#include <memory>
#include <pqxx/pqxx>
#include <string>

#include "db/store.h"
#include "tests/db/pg_test_db.h"
#include "tests/db/test_util.h"

namespace handclasp::db {

using ::handclasp::testing::PgTestDatabase;
using testing::FakeClock;
using testing::MakeCalibration;
using testing::MakeCell;
using testing::MakePoints;
using testing::RawDb;
using testing::TempDir;

enum class Engine { kSqlite, kPostgres };

inline std::string EngineName(const ::testing::TestParamInfo<Engine>& info) {
  return info.param == Engine::kSqlite ? "sqlite" : "postgres";
}

// What a raw statement did: ran, or was refused by a constraint or a
// trigger of the schema (anything else, e.g. a syntax error, is neither).
struct RawOutcome {
  bool ok = false;
  bool refused = false;
  std::string message;
  // The message in lower case: the engines spell their own errors
  // ("FOREIGN KEY constraint failed", "violates foreign key constraint").
  std::string lower() const {
    std::string text = message;
    for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return text;
  }
};

class StoreFixture : public ::testing::Test {
 protected:
  virtual Engine engine() const = 0;

  void SetUp() override {
    if (engine() == Engine::kPostgres) {
      if (!PgTestDatabase::Available()) GTEST_SKIP() << PgTestDatabase::kUnavailableMessage;
      pg_ = std::make_unique<PgTestDatabase>();
    }
    path_ = dir_.File("handclasp.db");
    Open();
  }

  // A store on the same data (another process's view of the file or the
  // database), on the fixture's clock.
  StatusOr<std::unique_ptr<Store>> OpenAnother() {
    if (engine() == Engine::kPostgres) {
      PostgresOptions options;
      options.clock_us = clock_.Fn();
      return Store::OpenPostgres(pg_->uri(), options);
    }
    SqliteOptions options;
    options.clock_us = clock_.Fn();
    return Store::OpenSqlite(path_, options);
  }
  // Closes and reopens the store (as a server restart would).
  void Open() {
    store_.reset();
    StatusOr<std::unique_ptr<Store>> opened = OpenAnother();
    ASSERT_TRUE(opened.ok()) << opened.status().ToString();
    store_ = std::move(*opened);
  }

  RawOutcome RawExec(const std::string& sql) {
    RawOutcome outcome;
    if (engine() == Engine::kSqlite) {
      RawDb raw(path_);
      const int rc = raw.Exec(sql);
      outcome.ok = rc == SQLITE_OK;
      outcome.refused = (rc & 0xff) == SQLITE_CONSTRAINT;
      outcome.message = raw.Message();
      return outcome;
    }
    try {
      pqxx::connection c(pg_->uri());
      pqxx::nontransaction tx(c);
      tx.exec(sql);
      outcome.ok = true;
    } catch (const pqxx::sql_error& e) {
      // Class 23: integrity constraint violations; P0001: RAISE EXCEPTION in
      // a trigger.
      outcome.refused = e.sqlstate().rfind("23", 0) == 0 || e.sqlstate() == "P0001";
      outcome.message = e.what();
    }
    return outcome;
  }
  int64_t RawInt(const std::string& sql) {
    if (engine() == Engine::kSqlite) {
      RawDb raw(path_);
      return raw.Int(sql);
    }
    pqxx::connection c(pg_->uri());
    pqxx::nontransaction tx(c);
    return tx.exec1(sql)[0].as<int64_t>();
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
  std::string path_;  // the SQLite file (unused on PostgreSQL)
  std::unique_ptr<PgTestDatabase> pg_;
  FakeClock clock_;
  std::unique_ptr<Store> store_;
};

class StoreTest : public StoreFixture, public ::testing::WithParamInterface<Engine> {
 protected:
  Engine engine() const override { return GetParam(); }
};

class SqliteStoreTest : public StoreFixture {
 protected:
  Engine engine() const override { return Engine::kSqlite; }
};

// Runs a parameterised suite on both engines.
#define HANDCLASP_BOTH_ENGINES(suite)                                                             \
  INSTANTIATE_TEST_SUITE_P(Engines, suite, ::testing::Values(Engine::kSqlite, Engine::kPostgres), \
                           EngineName)

}  // namespace handclasp::db
