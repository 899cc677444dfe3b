// "An acknowledged write survives a power cut": the SIGKILL test
// (durability_test.cc) keeps the kernel's page cache, so it would pass with
// synchronous=OFF. Here the power is cut at the SQLite level
// (power_loss_vfs.h): hundreds of times, at a random operation of a write
// workload (concurrent AddPoints batches so that group-commit groups are in
// flight, calibrations, activations, rejections, each with its audit event)
// or of a migration, the disk keeps only what was synced plus a random part
// of the rest, possibly a torn sector. The reopened store must hold every
// acknowledged write exactly once, whole, and nothing partial or doubled
// (also when the requests are retried after the cut), with gapless numbers,
// a clean integrity_check and the latest schema. The last test proves the
// test: with the fsyncs dropped, the same checker must report losses.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "db/migrations.h"
#include "db/store.h"
#include "tests/db/old_schema.h"
#include "tests/db/power_loss_vfs.h"
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

using internal::kLatestSchemaVersion;
using testing::MakeCalibration;
using testing::MakeCell;
using testing::MakeOldFile;
using testing::PowerLossVfs;
using testing::RawDb;
using testing::TempDir;

constexpr const char* kCell = "c1";
constexpr int64_t kSession = 1;
constexpr int kPointWriters = 2;       // AddPoints threads, beside one decision thread
constexpr int kBatchesPerWriter = 10;  // of 1 to 4 points
constexpr int kCalibrations = 8;       // each maybe activated or rejected
constexpr int kWorkloadCuts = 400;
constexpr int kMigrationCuts = 120;
constexpr int kDropSyncRuns = 40;

// The seed of the whole test (HANDCLASP_POWER_LOSS_SEED overrides it); run i
// uses RunSeed(i). A failure names the run's seed. The cut points and the
// restored disk are reproducible from it; the interleaving of the threads
// is not.
uint64_t BaseSeed() {
  const char* env = std::getenv("HANDCLASP_POWER_LOSS_SEED");
  return env != nullptr ? std::strtoull(env, nullptr, 10) : 20240611;
}
uint64_t RunSeed(uint64_t base, int run) { return base * 1000003ULL + static_cast<uint64_t>(run); }

// A stand-in for the server's SHA-256 of a request: 64 lowercase hex digits,
// the same for the same text.
std::string ContentHash(const std::string& text) {
  std::string hex;
  for (uint64_t salt = 1; salt <= 4; ++salt) {
    uint64_t h = 14695981039346656037ULL ^ salt;
    for (const char c : text) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ULL;
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
    hex += buf;
  }
  return hex;
}

RequestKey KeyFor(const std::string& request_id) {
  return RequestKey{request_id, ContentHash(request_id), {}};
}

Calibration CalibrationFor(const std::string& request_id) {
  Calibration c = MakeCalibration(kCell, kSession, {1, 2, 3});
  c.label = request_id;  // identifies the version after the cut
  return c;
}

// The points of batch `batch` of writer `writer`: distinct coordinates, so a
// stored batch can be compared with what was sent.
std::vector<NewPoint> BatchPoints(int writer, int batch, int count) {
  std::vector<NewPoint> points;
  for (int k = 0; k < count; ++k) {
    NewPoint p;
    const double tag_mm = 1000.0 * writer + batch;
    p.p1_mm = {tag_mm, 10.0 * k, 0.25};
    p.p2_mm = {-tag_mm, 10.0 * k, 0.75};
    p.raw_pose1_json = "{\"writer\":" + std::to_string(writer) +
                       ",\"batch\":" + std::to_string(batch) + ",\"k\":" + std::to_string(k) + "}";
    points.push_back(p);
  }
  return points;
}

// --- what the workload did ----------------------------------------------------

struct BatchWrite {
  std::string request_id;
  std::vector<NewPoint> points;
  bool acked = false;
  std::vector<int64_t> ids;  // as acknowledged
};

struct CalibrationWrite {
  std::string request_id;  // also the label
  bool acked = false;
  int64_t version = 0;  // as acknowledged
};

enum class DecisionKind { kActivate, kReject };

struct DecisionWrite {
  DecisionKind kind = DecisionKind::kActivate;
  std::string request_id;  // also the reason
  int64_t version = 0;     // the version activated or rejected
  bool acked = false;
  int64_t seq = 0;  // activation seq, as acknowledged
};

struct WorkloadLog {
  std::vector<BatchWrite> batches;
  std::vector<CalibrationWrite> calibrations;
  std::vector<DecisionWrite> decisions;
  std::vector<std::string> unexpected;  // errors before the power was cut
  int64_t largest_group = 0;

  int64_t Acked() const {
    int64_t n = 0;
    for (const auto& w : batches) n += w.acked ? 1 : 0;
    for (const auto& w : calibrations) n += w.acked ? 1 : 0;
    for (const auto& w : decisions) n += w.acked ? 1 : 0;
    return n;
  }
  void Append(WorkloadLog&& other) {
    for (auto& w : other.batches) batches.push_back(std::move(w));
    for (auto& w : other.calibrations) calibrations.push_back(std::move(w));
    for (auto& w : other.decisions) decisions.push_back(std::move(w));
    for (auto& u : other.unexpected) unexpected.push_back(std::move(u));
  }
};

// The writes of the template file every run starts from (made before any
// cut, so they must always be there).
WorkloadLog TemplateWrites() {
  WorkloadLog log;
  BatchWrite seed;
  seed.request_id = "seed";
  seed.points = BatchPoints(9, 0, 3);
  seed.acked = true;
  seed.ids = {1, 2, 3};
  log.batches.push_back(seed);
  log.calibrations.push_back({"cal-seed", true, 1});
  log.decisions.push_back({DecisionKind::kActivate, "act-seed", 1, true, 1});
  return log;
}

// A store file holding TemplateWrites(), closed cleanly (no -wal left).
void MakeTemplate(const std::string& path) {
  StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path);
  ASSERT_TRUE(opened.ok()) << opened.status().ToString();
  Store& store = **opened;
  ASSERT_TRUE(store.CreateCell(MakeCell(kCell)).ok());
  Session s;
  s.cell_id = kCell;
  s.opened_by = "alice";
  ASSERT_TRUE(store.CreateSession(s).ok());
  const WorkloadLog log = TemplateWrites();
  ASSERT_TRUE(store.AddPoints(kCell, kSession, "seed", log.batches[0].points, "pc", "src").ok());
  ASSERT_TRUE(store.InsertCalibration(CalibrationFor("cal-seed"), "", KeyFor("cal-seed")).ok());
  ASSERT_TRUE(store.Activate(kCell, 1, "job", "act-seed", "", KeyFor("act-seed")).ok());
}

// One AddPoints thread: batches until the first error (after a cut every
// operation fails).
WorkloadLog WritePoints(Store& store, const PowerLossVfs& vfs, int writer, uint64_t seed) {
  WorkloadLog log;
  std::mt19937_64 rng(seed);
  for (int b = 0; b < kBatchesPerWriter && !vfs.cut(); ++b) {
    BatchWrite w;
    w.request_id = "w" + std::to_string(writer) + "-" + std::to_string(b);
    w.points = BatchPoints(writer, b, 1 + static_cast<int>(rng() % 4));
    StatusOr<AddPointsResult> r =
        store.AddPoints(kCell, kSession, w.request_id, w.points, "pc", "src", "peer");
    if (r.ok()) {
      w.acked = true;
      w.ids = r->point_ids;
      if (r->replayed) log.unexpected.push_back(w.request_id + ": replayed on its first call");
    }
    log.batches.push_back(std::move(w));
    if (!r.ok()) {
      if (!vfs.cut()) log.unexpected.push_back("AddPoints: " + r.status().ToString());
      break;
    }
  }
  return log;
}

// The decision thread: a calibration (the store's write of a solve result),
// then maybe its activation or rejection; now and then a checkpoint from a
// second connection, so that database pages are written (and the WAL
// restarted) while the power may go.
WorkloadLog WriteCalibrations(Store& store, const PowerLossVfs& vfs, const std::string& path,
                              uint64_t seed) {
  WorkloadLog log;
  std::mt19937_64 rng(seed);
  RawDb checkpointer(path);
  checkpointer.Exec("PRAGMA synchronous=FULL");
  for (int i = 0; i < kCalibrations && !vfs.cut(); ++i) {
    CalibrationWrite c;
    c.request_id = "cal-" + std::to_string(i);
    StatusOr<Calibration> stored =
        store.InsertCalibration(CalibrationFor(c.request_id), "peer", KeyFor(c.request_id));
    c.acked = stored.ok();
    if (stored.ok()) c.version = stored->version;
    log.calibrations.push_back(c);
    if (!stored.ok()) {
      if (!vfs.cut()) log.unexpected.push_back("InsertCalibration: " + stored.status().ToString());
      break;
    }
    const uint64_t choice = rng() % 4;
    if (choice <= 1) {
      DecisionWrite d{DecisionKind::kActivate, "act-" + std::to_string(i), c.version};
      StatusOr<ActivationEvent> e =
          store.Activate(kCell, c.version, "job", d.request_id, "peer", KeyFor(d.request_id));
      d.acked = e.ok();
      if (e.ok()) d.seq = e->seq;
      log.decisions.push_back(d);
      if (!e.ok()) {
        if (!vfs.cut()) log.unexpected.push_back("Activate: " + e.status().ToString());
        break;
      }
    } else if (choice == 2) {
      DecisionWrite d{DecisionKind::kReject, "rej-" + std::to_string(i), c.version};
      StatusOr<Rejection> r =
          store.Reject(kCell, c.version, "job", d.request_id, "peer", KeyFor(d.request_id));
      d.acked = r.ok();
      log.decisions.push_back(d);
      if (!r.ok()) {
        if (!vfs.cut()) log.unexpected.push_back("Reject: " + r.status().ToString());
        break;
      }
    }
    if (i % 3 == 2) checkpointer.Exec("PRAGMA wal_checkpoint(PASSIVE)");  // fails after a cut
  }
  return log;
}

// The workload: one warm-up batch (so the -wal file exists and was synced),
// then `before_threads` (arms the cut), then the writer threads at once.
WorkloadLog RunWorkload(Store& store, PowerLossVfs& vfs, const std::string& path, uint64_t seed,
                        const std::function<void()>& before_threads) {
  WorkloadLog log = TemplateWrites();
  BatchWrite warm;
  warm.request_id = "warm";
  warm.points = BatchPoints(8, 0, 2);
  StatusOr<AddPointsResult> r = store.AddPoints(kCell, kSession, "warm", warm.points, "pc", "src");
  warm.acked = r.ok();
  if (r.ok()) warm.ids = r->point_ids;
  if (!r.ok()) log.unexpected.push_back("warm-up: " + r.status().ToString());
  log.batches.push_back(warm);
  before_threads();

  std::vector<WorkloadLog> logs(kPointWriters + 1);
  std::vector<std::thread> threads;
  threads.reserve(kPointWriters + 1);
  for (int w = 0; w < kPointWriters; ++w) {
    threads.emplace_back([&, w] { logs[w] = WritePoints(store, vfs, w, seed + 17 * (w + 1)); });
  }
  threads.emplace_back([&] { logs[kPointWriters] = WriteCalibrations(store, vfs, path, seed); });
  for (auto& t : threads) t.join();
  for (auto& l : logs) log.Append(std::move(l));
  log.largest_group = store.GetWriteStats().largest_group;
  return log;
}

// --- the checker ----------------------------------------------------------------

// What a reopened file holds, measured against what the workload was told.
struct LossReport {
  int64_t acked_checked = 0;    // acknowledged writes looked for
  int64_t lost = 0;             // acknowledged but missing (or stored with other ids)
  int64_t duplicated = 0;       // stored twice, also after the requests were retried
  int64_t partial = 0;          // stored in part (a batch cut short, a write without its audit
                                // event or request-log row)
  int64_t broken = 0;           // the file: cannot open, integrity_check, schema, gaps in numbering
  int64_t unacked_present = 0;  // not acknowledged (in flight at the cut) but stored, whole: fine
  std::vector<std::string> problems;  // the first few, for the failure message

  void Add(int64_t* counter, const std::string& what) {
    ++*counter;
    if (problems.size() < 12) problems.push_back(what);
  }
  bool clean() const { return lost == 0 && duplicated == 0 && partial == 0 && broken == 0; }
  std::string Summary() const {
    std::string s = "acked " + std::to_string(acked_checked) + ", lost " + std::to_string(lost) +
                    ", duplicated " + std::to_string(duplicated) + ", partial " +
                    std::to_string(partial) + ", broken " + std::to_string(broken);
    for (const std::string& p : problems) s += "\n  " + p;
    return s;
  }
};

// The request_id in an audit event's details ("" when none).
std::string AuditRequestId(const std::string& details_json) {
  const std::string key = "\"request_id\":\"";
  const size_t at = details_json.find(key);
  if (at == std::string::npos) return {};
  const size_t begin = at + key.size();
  return details_json.substr(begin, details_json.find('"', begin) - begin);
}

// "key:value" rows of a two-column query, as a map from key to the count of
// rows and the last value.
std::map<std::string, std::pair<int, std::string>> KeyedRows(RawDb& raw, const std::string& sql) {
  std::map<std::string, std::pair<int, std::string>> rows;
  for (const std::string& row : raw.Column(sql)) {
    const size_t colon = row.find(':');
    auto& entry = rows[row.substr(0, colon)];
    ++entry.first;
    entry.second = colon == std::string::npos ? "" : row.substr(colon + 1);
  }
  return rows;
}

template <typename T>
bool Gapless(std::vector<T> numbers) {
  std::sort(numbers.begin(), numbers.end());
  for (size_t i = 0; i < numbers.size(); ++i) {
    if (numbers[i] != static_cast<T>(i + 1)) return false;
  }
  return true;
}

// The file-level checks: integrity and schema.
void CheckFile(RawDb& raw, LossReport* report) {
  const std::vector<std::string> integrity = raw.Column("PRAGMA integrity_check");
  if (integrity != std::vector<std::string>{"ok"}) {
    report->Add(&report->broken,
                "integrity_check: " + (integrity.empty() ? std::string("no rows") : integrity[0]));
  }
  const int64_t schema = raw.Int("PRAGMA user_version");
  if (schema != kLatestSchemaVersion) {
    report->Add(&report->broken, "schema version " + std::to_string(schema));
  }
}

struct StoredState {
  std::map<std::string, std::vector<Point>> points_by_request;
  std::vector<int64_t> point_ids;
  std::map<std::string, std::vector<int64_t>> versions_by_label;
  std::vector<int64_t> versions;
  std::map<std::string, std::vector<ActivationEvent>> activations_by_reason;
  std::vector<int64_t> seqs;
  std::map<std::string, int> audit_by_request;
  bool ok = true;
};

StoredState ReadState(Store& store, LossReport* report) {
  StoredState state;
  StatusOr<std::vector<Point>> points = store.GetAllPoints(kCell, kSession);
  if (!points.ok()) {
    report->Add(&report->broken, "GetAllPoints: " + points.status().ToString());
    state.ok = false;
    return state;
  }
  for (const Point& p : *points) {
    state.points_by_request[p.request_id].push_back(p);
    state.point_ids.push_back(p.id);
  }
  std::string token;
  do {
    CalibrationFilter filter;
    filter.view = CalibrationView::kBasic;
    StatusOr<Page<Calibration>> page = store.ListCalibrations(kCell, filter, kMaxPageSize, token);
    if (!page.ok()) {
      report->Add(&report->broken, "ListCalibrations: " + page.status().ToString());
      state.ok = false;
      return state;
    }
    for (const Calibration& c : page->items) {
      state.versions_by_label[c.label].push_back(c.version);
      state.versions.push_back(c.version);
    }
    token = page->next_page_token;
  } while (!token.empty());
  StatusOr<std::vector<ActivationEvent>> events = store.ListActivations(kCell, 0, 0);
  if (!events.ok()) {
    report->Add(&report->broken, "ListActivations: " + events.status().ToString());
    state.ok = false;
    return state;
  }
  for (const ActivationEvent& e : *events) {
    state.activations_by_reason[e.reason].push_back(e);
    state.seqs.push_back(e.seq);
  }
  do {
    StatusOr<Page<AuditEvent>> page = store.ListAuditEvents(kCell, kMaxPageSize, token);
    if (!page.ok()) {
      report->Add(&report->broken, "ListAuditEvents: " + page.status().ToString());
      state.ok = false;
      return state;
    }
    for (const AuditEvent& e : page->items)
      ++state.audit_by_request[AuditRequestId(e.details_json)];
    token = page->next_page_token;
  } while (!token.empty());
  return state;
}

bool SamePoints(const std::vector<Point>& stored, const std::vector<NewPoint>& sent) {
  if (stored.size() != sent.size()) return false;
  for (size_t i = 0; i < sent.size(); ++i) {
    if (stored[i].p1_mm != sent[i].p1_mm || stored[i].p2_mm != sent[i].p2_mm ||
        stored[i].raw_pose1_json != sent[i].raw_pose1_json ||
        stored[i].id != stored[0].id + static_cast<int64_t>(i)) {
      return false;
    }
  }
  return true;
}

// After the cut: every write of `log` is whole or absent, the acknowledged
// ones present exactly once with what their caller was told; then every
// request is retried (as a client does after losing its answer) and must
// not land twice.
LossReport CheckAfterPowerLoss(const std::string& path, const WorkloadLog& log) {
  LossReport report;
  report.acked_checked = log.Acked();
  SqliteOptions options;
  options.create_if_missing = false;
  StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path, options);
  if (!opened.ok()) {
    report.lost += report.acked_checked;
    report.Add(&report.broken, "reopen: " + opened.status().ToString());
    return report;
  }
  Store& store = **opened;
  RawDb raw(path);
  CheckFile(raw, &report);
  StoredState state = ReadState(store, &report);
  if (!state.ok) {
    report.lost += report.acked_checked;
    return report;
  }
  const auto point_requests = KeyedRows(
      raw, "SELECT request_id || ':' || first_point_id || ',' || point_count FROM point_requests");
  const auto request_log =
      KeyedRows(raw, "SELECT request_id || ':' || result_key FROM request_log");
  const auto rejections = KeyedRows(raw, "SELECT reason || ':' || version FROM rejections");

  if (!Gapless(state.point_ids)) report.Add(&report.broken, "point ids have gaps");
  if (!Gapless(state.versions)) report.Add(&report.broken, "calibration versions have gaps");
  if (!Gapless(state.seqs)) report.Add(&report.broken, "activation seqs have gaps");

  // A write is present, whole, with its audit event and its exactly-once row.
  auto audited_once = [&](const std::string& request_id) {
    auto it = state.audit_by_request.find(request_id);
    const int n = it == state.audit_by_request.end() ? 0 : it->second;
    if (n == 0) report.Add(&report.partial, request_id + ": stored without its audit event");
    if (n > 1)
      report.Add(&report.duplicated, request_id + ": " + std::to_string(n) + " audit events");
  };
  auto logged_as = [&](const std::string& request_id, int64_t key) {
    auto it = request_log.find(request_id);
    if (it == request_log.end() || it->second.second != std::to_string(key)) {
      report.Add(&report.partial, request_id + ": stored without its request-log row");
    }
  };
  auto absent_whole = [&](const std::string& request_id) {
    if (state.audit_by_request.count(request_id) != 0 || request_log.count(request_id) != 0 ||
        point_requests.count(request_id) != 0) {
      report.Add(&report.partial, request_id + ": absent, but its audit event or log row is there");
    }
  };

  std::map<std::string, bool> present;  // request id -> stored whole before the retries
  for (const BatchWrite& b : log.batches) {
    auto it = state.points_by_request.find(b.request_id);
    const size_t n = it == state.points_by_request.end() ? 0 : it->second.size();
    if (n == 0) {
      if (b.acked) report.Add(&report.lost, b.request_id + ": acknowledged batch lost");
      absent_whole(b.request_id);
      continue;
    }
    if (n > b.points.size()) {
      report.Add(&report.duplicated, b.request_id + ": " + std::to_string(n) + " points stored");
      continue;
    }
    if (!SamePoints(it->second, b.points)) {
      report.Add(&report.partial, b.request_id + ": stored " + std::to_string(n) + " of " +
                                      std::to_string(b.points.size()) + " points, or others");
      continue;
    }
    present[b.request_id] = true;
    report.unacked_present += b.acked ? 0 : 1;
    std::vector<int64_t> ids;
    for (const Point& p : it->second) ids.push_back(p.id);
    if (b.acked && ids != b.ids) {
      report.Add(&report.lost, b.request_id + ": stored under other ids than acknowledged");
    }
    auto row = point_requests.find(b.request_id);
    if (row == point_requests.end() ||
        row->second.second != std::to_string(ids[0]) + "," + std::to_string(ids.size())) {
      report.Add(&report.partial, b.request_id + ": points without their point_requests row");
    }
    audited_once(b.request_id);
  }
  for (const auto& stored : state.points_by_request) {
    const std::string& request_id = stored.first;
    const bool known = std::any_of(log.batches.begin(), log.batches.end(),
                                   [&](const BatchWrite& b) { return b.request_id == request_id; });
    if (!known) report.Add(&report.broken, "points of an unknown request '" + request_id + "'");
  }

  for (const CalibrationWrite& c : log.calibrations) {
    auto it = state.versions_by_label.find(c.request_id);
    const size_t n = it == state.versions_by_label.end() ? 0 : it->second.size();
    if (n == 0) {
      if (c.acked) report.Add(&report.lost, c.request_id + ": acknowledged calibration lost");
      absent_whole(c.request_id);
      continue;
    }
    if (n > 1) {
      report.Add(&report.duplicated,
                 c.request_id + ": stored as " + std::to_string(n) + " versions");
      continue;
    }
    present[c.request_id] = true;
    report.unacked_present += c.acked ? 0 : 1;
    const int64_t version = it->second[0];
    if (c.acked && version != c.version) {
      report.Add(&report.lost, c.request_id + ": stored as version " + std::to_string(version) +
                                   ", acknowledged " + std::to_string(c.version));
    }
    logged_as(c.request_id, version);
    audited_once(c.request_id);
  }

  for (const DecisionWrite& d : log.decisions) {
    size_t n = 0;
    int64_t key = 0;
    bool matches = true;
    if (d.kind == DecisionKind::kActivate) {
      auto it = state.activations_by_reason.find(d.request_id);
      n = it == state.activations_by_reason.end() ? 0 : it->second.size();
      if (n == 1) {
        key = it->second[0].seq;
        matches = it->second[0].version == d.version && (!d.acked || key == d.seq);
      }
    } else {
      auto it = rejections.find(d.request_id);
      n = it == rejections.end() ? 0 : static_cast<size_t>(it->second.first);
      key = d.version;
      matches = n != 1 || it->second.second == std::to_string(d.version);
    }
    if (n == 0) {
      if (d.acked) report.Add(&report.lost, d.request_id + ": acknowledged decision lost");
      absent_whole(d.request_id);
      continue;
    }
    if (n > 1) {
      report.Add(&report.duplicated, d.request_id + ": stored " + std::to_string(n) + " times");
      continue;
    }
    present[d.request_id] = true;
    report.unacked_present += d.acked ? 0 : 1;
    if (!matches) report.Add(&report.lost, d.request_id + ": stored otherwise than acknowledged");
    logged_as(d.request_id, key);
    audited_once(d.request_id);
  }

  // The retries: the same requests again. A stored one replays (same ids,
  // same version, same event) and writes nothing; a missing batch or
  // calibration lands now, once.
  for (const BatchWrite& b : log.batches) {
    StatusOr<AddPointsResult> r =
        store.AddPoints(kCell, kSession, b.request_id, b.points, "pc", "src", "retry");
    if (!r.ok()) {
      report.Add(&report.broken, b.request_id + ": retry failed: " + r.status().ToString());
    } else if (r->replayed != (present.count(b.request_id) > 0)) {
      report.Add(&report.duplicated,
                 b.request_id + ": retry replayed=" + std::to_string(r->replayed) +
                     " for a batch " + (present.count(b.request_id) > 0 ? "stored" : "missing"));
    }
  }
  for (const CalibrationWrite& c : log.calibrations) {
    StatusOr<Calibration> r =
        store.InsertCalibration(CalibrationFor(c.request_id), "retry", KeyFor(c.request_id));
    if (!r.ok()) {
      report.Add(&report.broken, c.request_id + ": retry failed: " + r.status().ToString());
    }
  }
  for (const DecisionWrite& d : log.decisions) {
    if (present.count(d.request_id) == 0) continue;
    const Status s =
        d.kind == DecisionKind::kActivate
            ? store.Activate(kCell, d.version, "job", d.request_id, "retry", KeyFor(d.request_id))
                  .status()
            : store.Reject(kCell, d.version, "job", d.request_id, "retry", KeyFor(d.request_id))
                  .status();
    if (!s.ok()) report.Add(&report.broken, d.request_id + ": retry failed: " + s.ToString());
  }
  LossReport after;
  StoredState retried = ReadState(store, &after);
  for (const BatchWrite& b : log.batches) {
    if (retried.points_by_request[b.request_id].size() != b.points.size()) {
      report.Add(&report.duplicated,
                 b.request_id + ": " +
                     std::to_string(retried.points_by_request[b.request_id].size()) +
                     " points after the retry");
    }
  }
  for (const CalibrationWrite& c : log.calibrations) {
    if (retried.versions_by_label[c.request_id].size() != 1) {
      report.Add(&report.duplicated,
                 c.request_id + ": " +
                     std::to_string(retried.versions_by_label[c.request_id].size()) +
                     " versions after the retry");
    }
  }
  if (retried.seqs.size() != state.seqs.size()) {
    report.Add(&report.duplicated, "a retried activation appended an event");
  }
  if (!Gapless(retried.point_ids) || !Gapless(retried.versions)) {
    report.Add(&report.broken, "numbering has gaps after the retries");
  }
  return report;
}

// --- the runs ---------------------------------------------------------------------

struct Totals {
  int runs = 0;
  int cut_runs = 0;  // runs in which the cut happened before the store closed
  int64_t acked = 0;
  int64_t unacked_present = 0;
  int64_t lost = 0;
  int lost_runs = 0;
  int dirty_runs = 0;
  int64_t largest_group = 0;
  int64_t pending_writes = 0;
  int64_t pending_applied = 0;
  int64_t torn_writes = 0;
};

// One workload run on a copy of `template_path`: cut at a random operation
// (within `budget`), restore the disk, check.
LossReport WorkloadRun(PowerLossVfs& vfs, const std::string& template_path, uint64_t seed,
                       int64_t budget, bool drop_syncs, Totals* totals) {
  TempDir dir;
  const std::string path = dir.File("h.db");
  std::filesystem::copy_file(template_path, path);
  vfs.Reset();
  std::mt19937_64 rng(seed);
  const int64_t cut_after = 1 + static_cast<int64_t>(rng() % static_cast<uint64_t>(budget));
  WorkloadLog log;
  {
    StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path);
    if (!opened.ok()) {
      LossReport report;
      report.Add(&report.broken, "open before the cut: " + opened.status().ToString());
      return report;
    }
    log = RunWorkload(**opened, vfs, path, seed, [&] {
      if (drop_syncs) vfs.set_drop_syncs(true);
      vfs.ArmCut(cut_after);
    });
  }  // closing: the checkpoint and the -wal delete happen under the cut too
  const bool was_cut = vfs.cut();
  const PowerLossVfs::RestoreStats restored = vfs.RestoreDurableImages(seed ^ 0x5eedULL);
  LossReport report = CheckAfterPowerLoss(path, log);
  for (const std::string& u : log.unexpected) report.Add(&report.broken, "unexpected error: " + u);
  ++totals->runs;
  totals->cut_runs += was_cut ? 1 : 0;
  totals->acked += report.acked_checked;
  totals->unacked_present += report.unacked_present;
  totals->lost += report.lost;
  totals->lost_runs += report.lost > 0 ? 1 : 0;
  totals->dirty_runs += report.clean() ? 0 : 1;
  totals->largest_group = std::max(totals->largest_group, log.largest_group);
  totals->pending_writes += restored.pending_writes;
  totals->pending_applied += restored.pending_applied;
  totals->torn_writes += restored.torn_writes;
  return report;
}

// Counted operations of one uncut workload run, from the arming point to
// the store closed: the range the cuts are drawn from.
int64_t MeasureWorkload(PowerLossVfs& vfs, const std::string& template_path) {
  TempDir dir;
  const std::string path = dir.File("h.db");
  std::filesystem::copy_file(template_path, path);
  vfs.Reset();
  int64_t start = 0;
  {
    StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path);
    EXPECT_TRUE(opened.ok()) << opened.status().ToString();
    if (!opened.ok()) return 1;
    const WorkloadLog log = RunWorkload(**opened, vfs, path, 1, [&] { start = vfs.ops(); });
    EXPECT_TRUE(log.unexpected.empty()) << log.unexpected[0];
  }
  return std::max<int64_t>(1, vfs.ops() - start);
}

void PrintTotals(const char* what, const Totals& t) {
  std::printf(
      "%s: %d runs, %d cut before the close, %lld acknowledged writes checked, %lld "
      "unacknowledged found whole, %lld lost in %d runs, %d runs not clean; largest group %lld; "
      "at the cuts %lld writes pending, %lld of them kept, %lld torn\n",
      what, t.runs, t.cut_runs, static_cast<long long>(t.acked),
      static_cast<long long>(t.unacked_present), static_cast<long long>(t.lost), t.lost_runs,
      t.dirty_runs, static_cast<long long>(t.largest_group),
      static_cast<long long>(t.pending_writes), static_cast<long long>(t.pending_applied),
      static_cast<long long>(t.torn_writes));
}

TEST(PowerLoss, AcknowledgedWritesSurviveCutsUnderLoad) {
  PowerLossVfs& vfs = PowerLossVfs::Install();
  TempDir dir;
  const std::string template_path = dir.File("template.db");
  ASSERT_NO_FATAL_FAILURE(MakeTemplate(template_path));
  const int64_t budget = MeasureWorkload(vfs, template_path);
  std::printf("workload: %lld counted operations from the first possible cut to the close\n",
              static_cast<long long>(budget));
  const uint64_t base = BaseSeed();
  Totals totals;
  for (int run = 0; run < kWorkloadCuts; ++run) {
    const uint64_t seed = RunSeed(base, run);
    const LossReport report = WorkloadRun(vfs, template_path, seed, budget, false, &totals);
    ASSERT_TRUE(report.clean()) << "run " << run << ", seed " << seed
                                << " (HANDCLASP_POWER_LOSS_SEED=" << base
                                << "): " << report.Summary();
  }
  PrintTotals("power loss under load", totals);
  EXPECT_GT(totals.cut_runs, kWorkloadCuts / 2) << "most cuts fell after the workload";
  EXPECT_GT(totals.largest_group, 1) << "no group commit was in flight";
  EXPECT_GT(totals.torn_writes, 0);
}

// --- migrations -------------------------------------------------------------------

// After a cut during the upgrade from `from` (and, if the open was
// acknowledged, one write after it): the upgrade is whole, old data intact
// and not doubled (migration 4's back-fill), the acknowledged write there.
LossReport CheckMigratedFile(const std::string& path, int from, bool upgrade_acked,
                             bool write_acked) {
  LossReport report;
  report.acked_checked = (upgrade_acked ? 1 : 0) + (write_acked ? 1 : 0);
  {
    RawDb raw(path);
    const int64_t schema = raw.Int("PRAGMA user_version");
    if (upgrade_acked && schema != kLatestSchemaVersion) {
      report.Add(&report.lost, "acknowledged upgrade lost: schema " + std::to_string(schema));
    }
    if (schema < from || schema > kLatestSchemaVersion) {
      report.Add(&report.broken, "schema " + std::to_string(schema) + " after the cut");
    }
  }
  SqliteOptions options;
  options.create_if_missing = false;
  StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path, options);
  if (!opened.ok()) {
    report.Add(&report.broken, "reopen: " + opened.status().ToString());
    return report;
  }
  Store& store = **opened;
  RawDb raw(path);
  CheckFile(raw, &report);
  StatusOr<Cell> after = store.GetCell("after");
  if (write_acked && !after.ok()) report.Add(&report.lost, "acknowledged CreateCell lost");
  if (after.ok()) {
    StatusOr<Page<AuditEvent>> audit = store.ListAuditEvents("after", 0, "");
    if (!audit.ok() || audit->items.size() != 1) {
      report.Add(&report.partial, "cell 'after' without exactly one audit event");
    }
  }
  if (from == 0) return report;
  StatusOr<std::vector<Point>> points = store.GetAllPoints("old", 1);
  if (!points.ok() || points->size() != 2) report.Add(&report.lost, "old points");
  StatusOr<ActiveCalibration> active = store.GetActiveCalibration("old", {});
  if (!active.ok() || active->calibration.version != 1) {
    report.Add(&report.lost, "old active calibration");
  }
  StatusOr<Page<AuditEvent>> audit = store.ListAuditEvents("old", 0, "");
  const size_t want = from < 4 ? 5 : 0;  // migration 4 back-fills the old history once
  if (!audit.ok()) {
    report.Add(&report.broken, "old audit: " + audit.status().ToString());
  } else if (audit->items.size() > want) {
    report.Add(&report.duplicated,
               "old history back-filled " + std::to_string(audit->items.size()) + " events");
  } else if (audit->items.size() < want) {
    report.Add(&report.partial,
               "old history back-filled " + std::to_string(audit->items.size()) + " events");
  }
  return report;
}

TEST(PowerLoss, CutsDuringMigrationLeaveAWholeSchema) {
  PowerLossVfs& vfs = PowerLossVfs::Install();
  TempDir dir;
  std::vector<std::string> templates;
  std::vector<int64_t> budgets;
  for (int from = 0; from < kLatestSchemaVersion; ++from) {
    templates.push_back(dir.File("from" + std::to_string(from) + ".db"));
    ASSERT_NO_FATAL_FAILURE(MakeOldFile(templates.back(), from));
    // The counted operations of an uncut upgrade, a write and the close.
    TempDir run_dir;
    const std::string path = run_dir.File("h.db");
    std::filesystem::copy_file(templates.back(), path);
    vfs.Reset();
    const int64_t start = vfs.ops();
    {
      StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path);
      ASSERT_TRUE(opened.ok()) << opened.status().ToString();
      ASSERT_TRUE((*opened)->CreateCell(MakeCell("after")).ok());
    }
    budgets.push_back(vfs.ops() - start);
  }
  const uint64_t base = BaseSeed();
  Totals totals;
  for (int run = 0; run < kMigrationCuts; ++run) {
    const int from = run % kLatestSchemaVersion;
    const uint64_t seed = RunSeed(base, 100000 + run);
    std::mt19937_64 rng(seed);
    TempDir run_dir;
    const std::string path = run_dir.File("h.db");
    std::filesystem::copy_file(templates[static_cast<size_t>(from)], path);
    vfs.Reset();
    vfs.ArmCut(1 + static_cast<int64_t>(rng() % static_cast<uint64_t>(budgets[from])));
    bool upgrade_acked = false;
    bool write_acked = false;
    {
      StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path);
      upgrade_acked = opened.ok();
      if (opened.ok()) write_acked = (*opened)->CreateCell(MakeCell("after")).ok();
      if (!vfs.cut() && (!upgrade_acked || !write_acked)) {
        ADD_FAILURE() << "error before the cut: "
                      << (opened.ok() ? "CreateCell" : opened.status().ToString());
      }
    }
    const bool was_cut = vfs.cut();
    const PowerLossVfs::RestoreStats restored = vfs.RestoreDurableImages(seed ^ 0x5eedULL);
    const LossReport report = CheckMigratedFile(path, from, upgrade_acked, write_acked);
    ASSERT_TRUE(report.clean()) << "run " << run << " from schema " << from << ", seed " << seed
                                << " (HANDCLASP_POWER_LOSS_SEED=" << base
                                << "): " << report.Summary();
    ++totals.runs;
    totals.cut_runs += was_cut ? 1 : 0;
    totals.acked += report.acked_checked;
    totals.pending_writes += restored.pending_writes;
    totals.pending_applied += restored.pending_applied;
    totals.torn_writes += restored.torn_writes;
  }
  PrintTotals("power loss during migrations", totals);
  EXPECT_GT(totals.cut_runs, kMigrationCuts / 2);
}

// --- the test of the test -----------------------------------------------------------

// The same workload on a disk that acknowledges fsync and keeps nothing: the
// checker must see acknowledged writes lost, or it could not see a store
// that stopped syncing.
TEST(PowerLoss, DroppedSyncsAreReportedAsLostWrites) {
  PowerLossVfs& vfs = PowerLossVfs::Install();
  TempDir dir;
  const std::string template_path = dir.File("template.db");
  ASSERT_NO_FATAL_FAILURE(MakeTemplate(template_path));
  const int64_t budget = MeasureWorkload(vfs, template_path);
  const uint64_t base = BaseSeed();
  Totals totals;
  for (int run = 0; run < kDropSyncRuns; ++run) {
    const uint64_t seed = RunSeed(base, 200000 + run);
    const LossReport report = WorkloadRun(vfs, template_path, seed, budget, true, &totals);
    if (!report.clean() && totals.dirty_runs <= 2) {
      std::printf("drop-syncs run %d (seed %llu): %s\n", run, static_cast<unsigned long long>(seed),
                  report.Summary().c_str());
    }
  }
  PrintTotals("dropped syncs", totals);
  EXPECT_GT(totals.lost_runs, 0) << "the checker saw no loss although no sync was kept";
  EXPECT_GT(totals.lost, 0);
}

}  // namespace
}  // namespace handclasp::db
