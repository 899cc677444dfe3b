// Helpers for the store tests: a temporary directory per test, a clock the
// test controls, raw SQLite access and record builders.
#pragma once

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <atomic>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "db/store.h"

namespace handclasp::db::testing {

class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "handclasp-db-XXXXXX").string();
    char* made = mkdtemp(pattern.data());
    EXPECT_NE(made, nullptr);
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  std::string File(const std::string& name) const {
    return (std::filesystem::path(path_) / name).string();
  }

 private:
  std::string path_;
};

// A clock the test sets; shared by copies of the options.
struct FakeClock {
  std::shared_ptr<std::atomic<int64_t>> now = std::make_shared<std::atomic<int64_t>>(1'000'000);
  void Set(int64_t t) { now->store(t); }
  int64_t Get() const { return now->load(); }
  std::function<int64_t()> Fn() const {
    auto n = now;
    return [n] { return n->load(); };
  }
};

// A raw connection to the file, to reach it behind the store's back.
class RawDb {
 public:
  explicit RawDb(const std::string& path) {
    EXPECT_EQ(sqlite3_open(path.c_str(), &db_), SQLITE_OK);
    sqlite3_extended_result_codes(db_, 1);
    EXPECT_EQ(Exec("PRAGMA foreign_keys=ON"), SQLITE_OK);
  }
  ~RawDb() { sqlite3_close(db_); }
  sqlite3* get() const { return db_; }
  // Returns the extended result code.
  int Exec(const std::string& sql) {
    return sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr);
  }
  std::string Message() const { return sqlite3_errmsg(db_); }
  int64_t Int(const std::string& sql) {
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &st, nullptr), SQLITE_OK)
        << sql << ": " << Message();
    int64_t v = -1;
    if (sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    return v;
  }
  std::vector<std::string> Column(const std::string& sql) {
    std::vector<std::string> out;
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &st, nullptr), SQLITE_OK)
        << sql << ": " << Message();
    while (sqlite3_step(st) == SQLITE_ROW) {
      const unsigned char* t = sqlite3_column_text(st, 0);
      out.emplace_back(t ? reinterpret_cast<const char*>(t) : "");
    }
    sqlite3_finalize(st);
    return out;
  }

 private:
  sqlite3* db_ = nullptr;
};

inline Cell MakeCell(const std::string& id) {
  Cell cell;
  cell.id = id;
  cell.display_name = "Cell " + id;
  cell.robot1 = Robot{"left", "ABB IRB 6700", "floor", {0, 0, 150}};
  cell.robot2 = Robot{"right", "KUKA KR 210", "wall", {0, 0, 200}};
  cell.created_by = "alice";
  return cell;
}

inline std::vector<NewPoint> MakePoints(int n, double offset = 0) {
  std::vector<NewPoint> points;
  for (int i = 0; i < n; ++i) {
    NewPoint p;
    p.p1_mm = {100.0 * i + offset, 2.5 * i, -1.0};
    p.p2_mm = {-3.0 * i, 100.0 * i + offset, 7.0};
    points.push_back(p);
  }
  return points;
}

inline const char* kHash = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

inline Calibration MakeCalibration(const std::string& cell, std::optional<int64_t> session,
                                   std::vector<int64_t> point_ids) {
  Calibration c;
  c.cell_id = cell;
  c.session_id = session;
  c.b1_R_b2 = {0, -1, 0, 1, 0, 0, 0, 0, 1};
  c.b1_t_b2_mm = {1000.5, -20.25, 3.125};
  c.quaternion_wxyz = {0.7071067811865476, 0, 0, 0.7071067811865476};
  c.euler_zyz_deg = {90, 0, 0};
  c.model = "floor:floor";
  c.estimator = "optimal";
  c.options_json = R"({"robust":false})";
  c.point_ids = std::move(point_ids);
  c.point_set_sha256 = kHash;
  c.residuals_json = "[0.1,0.2]";
  c.uncertainty_json = R"({"t95_mm":[0.1,0.1,0.2]})";
  c.diagnostics_json = R"({"sigma_min":0.5})";
  c.solver_summary = "converged";
  c.author = "bob";
  return c;
}

}  // namespace handclasp::db::testing
