// Store benchmark (not a ctest test). Populates one cell with 10,000
// versions (and 2,000 activation events) in a file with a million
// calibrations, then times the hot calls through the Store interface and
// prints p50 / p99 / max in microseconds.
//
//   store_bench [--calibrations N] [--dir DIR]
//
// Population goes around the store (one raw bulk transaction) for speed;
// the measured calls go through it. Without --dir the file is made in a
// temporary directory and removed afterwards.
#include <sqlite3.h>
#include <stdlib.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "db/store.h"

namespace {

using handclasp::StatusOr;
using handclasp::db::Calibration;
using handclasp::db::CalibrationFilter;
using handclasp::db::CalibrationState;
using handclasp::db::Cell;
using handclasp::db::Robot;
using handclasp::db::Store;

constexpr int64_t kBase_us = 1'700'000'000'000'000;
constexpr int64_t kStep_us = 60'000'000;  // a version a minute
constexpr int kBigVersions = 10'000;
constexpr int kPerSmallCell = 10'000;
constexpr const char* kHash = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

[[noreturn]] void Die(const std::string& what) {
  std::fprintf(stderr, "store_bench: %s\n", what.c_str());
  std::exit(1);
}

void Check(sqlite3* db, int rc, const char* what) {
  if (rc != SQLITE_OK && rc != SQLITE_DONE && rc != SQLITE_ROW) {
    Die(std::string(what) + ": " + sqlite3_errmsg(db));
  }
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

Cell MakeCell(const std::string& id) {
  Cell cell;
  cell.id = id;
  cell.robot1 = Robot{"left", "IRB 6700", "floor", {0, 0, 150}};
  cell.robot2 = Robot{"right", "KR 210", "wall", {0, 0, 200}};
  return cell;
}

// Inserts `versions` calibrations for `cell` (and, for the big cell, an
// activation every 5th version) with one prepared statement.
void BulkInsert(sqlite3* db, sqlite3_stmt* cal, sqlite3_stmt* act, const std::string& cell,
                int versions, bool activations) {
  int64_t seq = 0;
  int64_t previous = 0;
  for (int v = 1; v <= versions; ++v) {
    const int64_t t = kBase_us + v * kStep_us;
    sqlite3_bind_text(cal, 1, cell.c_str(), -1, SQLITE_STATIC);
    sqlite3_bind_int64(cal, 2, v);
    sqlite3_bind_double(cal, 3, 0.001 * v);
    sqlite3_bind_int64(cal, 4, t);
    Check(db, sqlite3_step(cal), "insert calibration");
    sqlite3_reset(cal);
    if (activations && v % 5 == 0) {
      sqlite3_bind_text(act, 1, cell.c_str(), -1, SQLITE_STATIC);
      sqlite3_bind_int64(act, 2, ++seq);
      sqlite3_bind_int64(act, 3, v);
      sqlite3_bind_int64(act, 4, t + 1'000'000);
      if (previous == 0) {
        sqlite3_bind_null(act, 5);
      } else {
        sqlite3_bind_int64(act, 5, previous);
      }
      Check(db, sqlite3_step(act), "insert activation");
      sqlite3_reset(act);
      previous = v;
    }
  }
}

void Populate(const std::string& path, int64_t total) {
  const auto start = std::chrono::steady_clock::now();
  const int small_cells =
      static_cast<int>(std::max<int64_t>(0, total - kBigVersions) / kPerSmallCell);
  {
    StatusOr<std::unique_ptr<Store>> store = Store::OpenSqlite(path);
    if (!store.ok()) Die(store.status().ToString());
    for (int i = 0; i < small_cells; ++i) {
      char id[16];
      std::snprintf(id, sizeof id, "c%04d", i);
      if (!(*store)->CreateCell(MakeCell(id)).ok()) Die("create cell");
    }
    if (!(*store)->CreateCell(MakeCell("big")).ok()) Die("create big cell");
  }
  sqlite3* db = nullptr;
  Check(db, sqlite3_open(path.c_str(), &db), "open");
  // Setup only: the measured store connections use synchronous=FULL.
  Check(db, sqlite3_exec(db, "PRAGMA synchronous=OFF; BEGIN", nullptr, nullptr, nullptr), "begin");
  sqlite3_stmt* cal = nullptr;
  const std::string insert =
      "INSERT INTO calibrations (cell_id, version, session_id, r11, r12, "
      "r13, r21, r22, r23, r31, r32, r33, tx, ty, tz, qw, qx, qy, qz, "
      "euler_z1_deg, euler_y_deg, euler_z2_deg, model, estimator, options, "
      "point_ids, point_count, point_set_sha256, residuals, uncertainty, "
      "diagnostics, solver_summary, author, create_time) VALUES (?1, ?2, "
      "NULL, 0, -1, 0, 1, 0, 0, 0, 0, 1, 1000 + ?3, -20, 3, 0.7071, 0, 0, "
      "0.7071, 90, 0, 0, 'floor:floor', 'optimal', '{\"robust\":false}', "
      "'[1,2,3,4,5,6,7,8]', 8, '" +
      std::string(kHash) +
      "', '[0.1,0.2,0.3,0.1,0.2,0.3,0.1,0.2]', '{\"t95_mm\":[0.1,0.1,0.2]}', "
      "NULL, 'converged', 'job', ?4)";
  Check(db, sqlite3_prepare_v2(db, insert.c_str(), -1, &cal, nullptr), "prepare");
  sqlite3_stmt* act = nullptr;
  Check(db,
        sqlite3_prepare_v2(db,
                           "INSERT INTO activations VALUES (?1, ?2, ?3, ?4, "
                           "'job', 'scheduled', ?5)",
                           -1, &act, nullptr),
        "prepare");
  for (int i = 0; i < small_cells; ++i) {
    char id[16];
    std::snprintf(id, sizeof id, "c%04d", i);
    BulkInsert(db, cal, act, id, kPerSmallCell, false);
    if ((i + 1) % 10 == 0) {
      std::fprintf(stderr, "  %d calibrations, %.0f s\n", (i + 1) * kPerSmallCell, Seconds(start));
    }
  }
  BulkInsert(db, cal, act, "big", kBigVersions, true);
  sqlite3_finalize(cal);
  sqlite3_finalize(act);
  Check(db, sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr), "commit");
  Check(db, sqlite3_exec(db, "PRAGMA wal_checkpoint(TRUNCATE)", nullptr, nullptr, nullptr),
        "checkpoint");
  sqlite3_close(db);
  std::printf(
      "populated %lld calibrations (%d cells + 'big' with %d) in "
      "%.1f s, file %.0f MB\n",
      static_cast<long long>(small_cells) * kPerSmallCell + kBigVersions, small_cells, kBigVersions,
      Seconds(start), std::filesystem::file_size(path) / 1e6);
}

void Time(const char* name, int n, const std::function<bool(int)>& call) {
  std::vector<double> us;
  us.reserve(n);
  for (int i = 0; i < std::min(n, 20); ++i) call(i);  // warm up
  for (int i = 0; i < n; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const bool ok = call(i);
    us.push_back(
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    if (!ok) Die(std::string(name) + " failed");
  }
  std::sort(us.begin(), us.end());
  auto at = [&](double q) {
    return us[std::min(us.size() - 1, static_cast<size_t>(q * us.size()))];
  };
  std::printf("| %-44s | %6d | %9.1f | %9.1f | %9.1f |\n", name, n, at(0.50), at(0.99), us.back());
}

}  // namespace

int main(int argc, char** argv) {
  int64_t total = 1'000'000;
  std::string dir;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--calibrations") == 0 && i + 1 < argc) {
      total = std::atoll(argv[++i]);
    } else if (std::strcmp(argv[i], "--dir") == 0 && i + 1 < argc) {
      dir = argv[++i];
    } else {
      std::fprintf(stderr, "usage: store_bench [--calibrations N] [--dir D]\n");
      return 2;
    }
  }
  bool remove_dir = false;
  if (dir.empty()) {
    std::string pattern =
        (std::filesystem::temp_directory_path() / "handclasp-bench-XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) Die("mkdtemp");
    dir = pattern;
    remove_dir = true;
  }
  const std::string path = (std::filesystem::path(dir) / "bench.db").string();
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
  std::printf("sqlite %s, %s\n", sqlite3_libversion(), path.c_str());
  Populate(path, total);

  StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path);
  if (!opened.ok()) Die(opened.status().ToString());
  Store& store = **opened;
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int64_t> version(1, kBigVersions);
  std::uniform_int_distribution<int64_t> when(kBase_us, kBase_us + (kBigVersions + 10) * kStep_us);

  std::printf("\n| %-44s | %6s | %9s | %9s | %9s |\n", "call (cell 'big')", "n", "p50 us", "p99 us",
              "max us");
  std::printf("|%s|%s|%s|%s|%s|\n", std::string(46, '-').c_str(), std::string(8, '-').c_str(),
              std::string(11, '-').c_str(), std::string(11, '-').c_str(),
              std::string(11, '-').c_str());
  Time("ListCalibrations first page (50, full)", 2000, [&](int) {
    auto r = store.ListCalibrations("big", {}, 50, "");
    return r.ok() && r->items.size() == 50 && r->items[0].version >= 10000;
  });
  CalibrationFilter basic;
  basic.view = handclasp::db::CalibrationView::kBasic;
  Time("ListCalibrations first page (50, basic)", 2000, [&](int) {
    auto r = store.ListCalibrations("big", basic, 50, "");
    return r.ok() && r->items.size() == 50;
  });
  Time("ListCalibrations random 1-day window (50)", 2000, [&](int) {
    CalibrationFilter f;
    f.since_us = when(rng) - 86'400'000'000;
    f.until_us = *f.since_us + 86'400'000'000;
    return store.ListCalibrations("big", f, 50, "").ok();
  });
  Time("ListCalibrations 10 pages of 100 (tokens)", 500, [&](int) {
    std::string token;
    StatusOr<handclasp::db::Page<Calibration>> r = store.ListCalibrations("big", basic, 100, "");
    // Walk to the 10th page of 100; time is per page.
    for (int p = 0; p < 9 && r.ok(); ++p) {
      r = store.ListCalibrations("big", basic, 100, r->next_page_token);
    }
    return r.ok();
  });
  CalibrationFilter candidates;
  candidates.state = CalibrationState::kCandidate;
  Time("ListCalibrations state=CANDIDATE (50)", 2000,
       [&](int) { return store.ListCalibrations("big", candidates, 50, "").ok(); });
  Time("GetActiveCalibration at random T", 5000, [&](int) {
    auto r = store.GetActiveCalibration("big", when(rng));
    return r.ok() || r.status().code() == handclasp::StatusCode::kNotFound;
  });
  Time("GetActiveCalibration now", 5000,
       [&](int) { return store.GetActiveCalibration("big", std::nullopt).ok(); });
  Time("GetCalibration random version", 5000,
       [&](int) { return store.GetCalibration("big", version(rng)).ok(); });
  Calibration record;
  record.cell_id = "big";
  record.model = "floor:floor";
  record.estimator = "optimal";
  record.point_set_sha256 = kHash;
  record.residuals_json = "[0.1,0.2]";
  Time("InsertCalibration (durable commit)", 300,
       [&](int) { return store.InsertCalibration(record).ok(); });
  Time("Activate (durable commit)", 300,
       [&](int i) { return store.Activate("big", kBigVersions + 1 + (i % 2), "bench", "").ok(); });
  {
    // The floor under every write: one row, BEGIN IMMEDIATE, COMMIT with
    // synchronous=FULL in WAL mode.
    sqlite3* db = nullptr;
    Check(db, sqlite3_open(path.c_str(), &db), "open");
    Check(db,
          sqlite3_exec(db,
                       "PRAGMA synchronous=FULL; CREATE TABLE IF NOT EXISTS "
                       "bench_bare (x INTEGER)",
                       nullptr, nullptr, nullptr),
          "bare setup");
    Time("bare one-row commit (raw SQLite, FULL)", 300, [&](int i) {
      const std::string sql =
          "BEGIN IMMEDIATE; INSERT INTO bench_bare "
          "VALUES (" +
          std::to_string(i) + "); COMMIT";
      return sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr) == SQLITE_OK;
    });
    sqlite3_close(db);
  }
  opened.value().reset();
  if (remove_dir) std::filesystem::remove_all(dir);
  return 0;
}
