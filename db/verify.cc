// handclasp::db::VerifySqlite (db/backup.h): every promise the store makes
// about its file, checked from the file alone. Each check is a query over
// one read snapshot; a failed promise is a finding naming the resource.
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/resource_names.h"
#include "db/backup.h"
#include "db/migrations.h"
#include "db/sqlite_connection.h"
#include "db/store_contract.h"

namespace handclasp::db {
namespace {

using internal::Connection;
using internal::StatementRef;

// Gapless numbering from 1 within each group: MIN(n) = 1 and MAX(n) = COUNT.
constexpr const char* kSessionNumberingSql =
    "SELECT cell_id, COUNT(*), MIN(id), MAX(id) FROM sessions GROUP BY cell_id "
    "HAVING MIN(id) <> 1 OR MAX(id) <> COUNT(*)";
constexpr const char* kPointNumberingSql =
    "SELECT cell_id, session_id, COUNT(*), MIN(id), MAX(id) FROM points "
    "GROUP BY cell_id, session_id HAVING MIN(id) <> 1 OR MAX(id) <> COUNT(*)";
constexpr const char* kCalibrationNumberingSql =
    "SELECT cell_id, COUNT(*), MIN(version), MAX(version) FROM calibrations GROUP BY cell_id "
    "HAVING MIN(version) <> 1 OR MAX(version) <> COUNT(*)";
constexpr const char* kActivationNumberingSql =
    "SELECT cell_id, COUNT(*), MIN(seq), MAX(seq) FROM activations GROUP BY cell_id "
    "HAVING MIN(seq) <> 1 OR MAX(seq) <> COUNT(*)";
// Each event against the one before it (NULL columns for seq 1).
constexpr const char* kActivationChainSql =
    "SELECT a.cell_id, a.seq, a.version, a.previous_version, a.activated_time, p.version, "
    "p.activated_time, (SELECT reject_time FROM rejections r "
    "WHERE r.cell_id = a.cell_id AND r.version = a.version) "
    "FROM activations a LEFT JOIN activations p ON p.cell_id = a.cell_id AND p.seq = a.seq - 1 "
    "ORDER BY a.cell_id, a.seq";
// The latest event of each cell whose version has a rejection.
constexpr const char* kRejectedActiveSql =
    "SELECT a.cell_id, a.version FROM activations a JOIN rejections r "
    "ON r.cell_id = a.cell_id AND r.version = a.version "
    "WHERE a.seq = (SELECT MAX(seq) FROM activations b WHERE b.cell_id = a.cell_id)";
constexpr const char* kCalibrationTimesSql =
    "SELECT c.cell_id, c.version, c.create_time, p.create_time FROM calibrations c "
    "JOIN calibrations p ON p.cell_id = c.cell_id AND p.version = c.version - 1 "
    "WHERE c.create_time < p.create_time";
constexpr const char* kCalibrationPointSetsSql =
    "SELECT cell_id, version, session_id, point_ids, point_count, point_set_sha256 "
    "FROM calibrations ORDER BY cell_id, session_id, version";
constexpr const char* kSessionPointsSql =
    "SELECT id, p1_x, p1_y, p1_z, p2_x, p2_y, p2_z FROM points "
    "WHERE cell_id = ? AND session_id = ? ORDER BY id";

class Verifier {
 public:
  Verifier(Connection& c, const PointSetHasher& hasher) : c_(c), hasher_(hasher) {}

  Status Run(VerifyReport* report) {
    report_ = report;
    if (Status s = PragmaChecks(); !s.ok()) return s;
    if (Status s = Counts(); !s.ok()) return s;
    if (Status s = Numbering(); !s.ok()) return s;
    if (Status s = ActivationChain(); !s.ok()) return s;
    if (Status s = CalibrationTimes(); !s.ok()) return s;
    return PointSets();
  }

 private:
  void Find(std::string check, std::string resource, std::string detail) {
    report_->findings.push_back({std::move(check), std::move(resource), std::move(detail)});
  }

  // Runs `sql` and calls row(statement) for every row.
  template <typename Row>
  Status ForEachRow(const char* sql, Row&& row) {
    StatusOr<StatementRef> st = c_.Prepare(sql);
    if (!st.ok()) return st.status();
    while (true) {
      StatusOr<bool> has = (*st)->Step();
      if (!has.ok()) return has.status();
      if (!*has) break;
      row(**st);
    }
    return (*st)->CheckColumns();
  }

  Status PragmaChecks() {
    Status s = ForEachRow("PRAGMA integrity_check", [&](internal::Statement& st) {
      const std::string line = st.Text(0);
      if (line != "ok") Find("integrity_check", "", line);
    });
    if (!s.ok()) return s;
    return ForEachRow("PRAGMA foreign_key_check", [&](internal::Statement& st) {
      Find("foreign_key_check", st.Text(0),
           "row " + st.Text(1) + " refers to a missing row of " + st.Text(2));
    });
  }

  Status Counts() {
    const std::pair<const char*, int64_t*> counts[] = {
        {"SELECT COUNT(*) FROM cells", &report_->cells},
        {"SELECT COUNT(*) FROM sessions", &report_->sessions},
        {"SELECT COUNT(*) FROM points", &report_->points},
        {"SELECT COUNT(*) FROM calibrations", &report_->calibrations},
        {"SELECT COUNT(*) FROM activations", &report_->activations}};
    for (const auto& [sql, out] : counts) {
      StatusOr<int64_t> n = c_.QueryInt(sql);
      if (!n.ok()) return n.status();
      *out = *n;
    }
    return OkStatus();
  }

  Status Numbering() {
    auto per_cell = [&](const char* sql, const char* check, const char* what) {
      return ForEachRow(sql, [&](internal::Statement& st) {
        Find(check, CellName(st.Text(0)),
             std::string(what) + " are not numbered 1.." + std::to_string(st.Int64(1)) +
                 " without gaps: they run from " + std::to_string(st.Int64(2)) + " to " +
                 std::to_string(st.Int64(3)));
      });
    };
    if (Status s = per_cell(kSessionNumberingSql, "session_numbering", "sessions"); !s.ok()) {
      return s;
    }
    if (Status s = per_cell(kCalibrationNumberingSql, "calibration_numbering", "versions");
        !s.ok()) {
      return s;
    }
    if (Status s = per_cell(kActivationNumberingSql, "activation_numbering", "activation events");
        !s.ok()) {
      return s;
    }
    return ForEachRow(kPointNumberingSql, [&](internal::Statement& st) {
      Find("point_numbering", SessionName(st.Text(0), st.Int64(1)),
           "points are not numbered 1.." + std::to_string(st.Int64(2)) +
               " without gaps: they run from " + std::to_string(st.Int64(3)) + " to " +
               std::to_string(st.Int64(4)));
    });
  }

  Status ActivationChain() {
    Status s = ForEachRow(kActivationChainSql, [&](internal::Statement& st) {
      const std::string cell = st.Text(0);
      const int64_t seq = st.Int64(1);
      const int64_t version = st.Int64(2);
      const std::optional<int64_t> previous = st.OptionalInt64(3);
      const int64_t time = st.Int64(4);
      const std::optional<int64_t> before_version = st.OptionalInt64(5);
      const std::optional<int64_t> before_time = st.OptionalInt64(6);
      const std::optional<int64_t> reject_time = st.OptionalInt64(7);
      const std::string resource = CellName(cell) + " activation " + std::to_string(seq);
      if (seq > 1 && !before_version) return;  // a gap: reported by the numbering check
      if (previous != before_version) {
        Find("activation_chain", resource,
             "previous_version is " + (previous ? std::to_string(*previous) : "none") +
                 " but the event before it activated " +
                 (before_version ? std::to_string(*before_version) : "nothing"));
      }
      if (before_time && time < *before_time) {
        Find("activation_chain", resource, "activated before the event before it");
      }
      if (reject_time && *reject_time <= time) {
        Find("activation_chain", resource,
             "activates " + CalibrationName(cell, version) + " after it was rejected");
      }
    });
    if (!s.ok()) return s;
    return ForEachRow(kRejectedActiveSql, [&](internal::Statement& st) {
      Find("activation_chain", CalibrationName(st.Text(0), st.Int64(1)),
           "the active version is rejected");
    });
  }

  Status CalibrationTimes() {
    return ForEachRow(kCalibrationTimesSql, [&](internal::Statement& st) {
      Find("calibration_times", CalibrationName(st.Text(0), st.Int64(1)),
           "created before the version before it");
    });
  }

  struct StoredPoint {
    std::array<double, 3> p1_mm, p2_mm;
  };

  // The points of one session by id (the last session read is kept: the
  // calibrations are read in session order).
  StatusOr<const std::map<int64_t, StoredPoint>*> SessionPoints(const std::string& cell,
                                                                int64_t session) {
    if (cached_cell_ == cell && cached_session_ == session) return &cached_points_;
    cached_points_.clear();
    cached_cell_ = cell;
    cached_session_ = session;
    StatusOr<StatementRef> st = c_.Prepare(kSessionPointsSql);
    if (!st.ok()) return st.status();
    if (Status s = (*st)->BindAll(cell, session); !s.ok()) return s;
    while (true) {
      StatusOr<bool> has = (*st)->Step();
      if (!has.ok()) return has.status();
      if (!*has) break;
      cached_points_[(*st)->Int64(0)] = {{(*st)->Double(1), (*st)->Double(2), (*st)->Double(3)},
                                         {(*st)->Double(4), (*st)->Double(5), (*st)->Double(6)}};
    }
    return &cached_points_;
  }

  struct CalibrationRow {
    std::string cell;
    int64_t version = 0;
    std::optional<int64_t> session;
    std::string point_ids_json;
    int64_t point_count = 0;
    std::string sha256;
  };

  Status PointSets() {
    std::vector<CalibrationRow> rows;
    Status s = ForEachRow(kCalibrationPointSetsSql, [&](internal::Statement& st) {
      rows.push_back(
          {st.Text(0), st.Int64(1), st.OptionalInt64(2), st.Text(3), st.Int64(4), st.Text(5)});
    });
    if (!s.ok()) return s;
    for (const CalibrationRow& row : rows) {
      const std::string name = CalibrationName(row.cell, row.version);
      StatusOr<std::vector<int64_t>> ids = internal::ParsePointIds(row.point_ids_json);
      if (!ids.ok()) {
        Find("point_set", name, "point_ids is not a list of ids: " + ids.status().message());
        continue;
      }
      if (static_cast<int64_t>(ids->size()) != row.point_count) {
        Find("point_set", name,
             "point_count is " + std::to_string(row.point_count) + " but point_ids lists " +
                 std::to_string(ids->size()));
      }
      if (!row.session) {
        if (!ids->empty()) Find("point_set", name, "an imported result lists points");
        continue;  // an imported result has no point set to hash
      }
      StatusOr<const std::map<int64_t, StoredPoint>*> points =
          SessionPoints(row.cell, *row.session);
      if (!points.ok()) return points.status();
      std::vector<PointSetEntry> entries;
      bool complete = true;
      for (int64_t id : *ids) {
        const auto it = (*points)->find(id);
        if (it == (*points)->end()) {
          Find("point_set", name,
               PointName(row.cell, *row.session, id) + " is listed but not stored");
          complete = false;
          continue;
        }
        entries.push_back(
            {PointName(row.cell, *row.session, id), it->second.p1_mm, it->second.p2_mm});
      }
      if (!complete) continue;
      const std::string recomputed = hasher_(entries);
      if (recomputed != row.sha256) {
        Find("point_set_sha256", name,
             "the stored points hash to " + recomputed + ", not to the recorded " + row.sha256 +
                 ": a point of the set was changed after the calibration was computed");
      }
    }
    return OkStatus();
  }

  Connection& c_;
  const PointSetHasher& hasher_;
  VerifyReport* report_ = nullptr;
  std::string cached_cell_;
  int64_t cached_session_ = -1;
  std::map<int64_t, StoredPoint> cached_points_;
};

}  // namespace

StatusOr<VerifyReport> VerifySqlite(const std::string& path, const PointSetHasher& hasher) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return NotFoundError("--db " + path + ": no such file");
  internal::ConnectionOptions options;
  options.reader = true;
  options.create_if_missing = false;
  StatusOr<std::unique_ptr<Connection>> c = Connection::Open(path, options);
  if (!c.ok()) return c.status().Annotated("--db " + path);
  StatusOr<int64_t> app_id = (*c)->QueryInt("PRAGMA application_id");
  if (!app_id.ok()) return app_id.status().Annotated("--db " + path);
  if (*app_id != internal::kApplicationId) {
    return FailedPreconditionError("--db " + path + " is not a handclasp store (application_id " +
                                   std::to_string(*app_id) + ")");
  }
  StatusOr<int64_t> schema = (*c)->QueryInt("PRAGMA user_version");
  if (!schema.ok()) return schema.status().Annotated("--db " + path);
  if (*schema != internal::kLatestSchemaVersion) {
    return FailedPreconditionError(
        "--db " + path + " has schema " + std::to_string(*schema) + ", this binary checks schema " +
        std::to_string(internal::kLatestSchemaVersion) +
        (*schema < internal::kLatestSchemaVersion ? ": start handclaspd on it once to migrate it"
                                                  : ": use a newer handclaspd"));
  }
  StatusOr<internal::Transaction> tx =
      internal::Transaction::Begin(**c, internal::Transaction::Mode::kRead);
  if (!tx.ok()) return tx.status();
  VerifyReport report;
  Verifier verifier(**c, hasher);
  if (Status s = verifier.Run(&report); !s.ok()) return s.Annotated("verify " + path);
  (void)tx->Commit();
  return report;
}

}  // namespace handclasp::db
