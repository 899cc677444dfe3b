// PostgresStore: calibrations, activations, rejections, the audit log and
// the request log's read.
#include "core/resource_names.h"
#include "db/postgres_listener.h"
#include "db/postgres_rows.h"
#include "db/postgres_store.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {
namespace {

// The first id of `ids` (in list order) that is not a point of the session.
constexpr PgQuery kMissingPoint{
    "missing_point",
    "SELECT j.id FROM unnest($3::bigint[]) WITH ORDINALITY AS j(id, k) "
    "WHERE NOT EXISTS (SELECT 1 FROM points p WHERE p.cell_id = $1 AND p.session_id = $2 "
    "AND p.id = j.id) ORDER BY j.k LIMIT 1"};
constexpr PgQuery kLastCalibration{"last_calibration",
                                   "SELECT version, create_time FROM calibrations "
                                   "WHERE cell_id = $1 ORDER BY version DESC LIMIT 1"};
constexpr PgQuery kInsertCalibration{
    "insert_calibration",
    "INSERT INTO calibrations (cell_id, version, session_id, r11, r12, r13, r21, r22, r23, r31, "
    "r32, r33, tx, ty, tz, qw, qx, qy, qz, euler_z1_deg, euler_y_deg, euler_z2_deg, model, "
    "estimator, options, point_ids, point_count, point_set_sha256, residuals, uncertainty, "
    "diagnostics, solver_summary, label, author, create_time, tool_offsets) VALUES ($1, $2, $3, "
    "$4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18, $19, $20, $21, $22, "
    "$23, $24, $25, $26, $27, $28, $29, $30, $31, $32, $33, $34, $35, $36)"};
// Time window -> version range (create times never decrease with version).
constexpr PgQuery kFirstVersionAtOrAfter{
    "first_version_at_or_after",
    "SELECT version FROM calibrations WHERE cell_id = $1 AND create_time >= $2 "
    "ORDER BY create_time, version LIMIT 1"};
constexpr PgQuery kLastVersionBefore{
    "last_version_before",
    "SELECT version FROM calibrations WHERE cell_id = $1 AND create_time < $2 "
    "ORDER BY create_time DESC, version DESC LIMIT 1"};
// History, newest first: $1 cell, $2 full view, $3..$4 version range, $5
// state (0 = any), $6 limit; the active version read in the same statement.
constexpr PgQuery kListCalibrations{
    "list_calibrations",
    "SELECT * FROM (" HC_PG_CALIBRATION_SELECT_FOR(HC_PG_ACTIVE_VERSION_OF_CELL, "$2::boolean")
    "WHERE c.cell_id = $1 AND c.version BETWEEN $3 AND $4) x "
    "WHERE ($5::int = 0 OR x.state = $5::int) ORDER BY x.version DESC LIMIT $6"};
// "Active at T": $1 cell, $2 T.
constexpr PgQuery kActiveAt{"active_at",
                            "SELECT " HC_PG_ACTIVATION_COLUMNS
                            " FROM activations WHERE cell_id = $1 AND activated_time <= $2 "
                            "ORDER BY activated_time DESC, seq DESC LIMIT 1"};
constexpr PgQuery kInsertActivation{"insert_activation",
                                    "INSERT INTO activations (" HC_PG_ACTIVATION_COLUMNS
                                    ") VALUES ($1, $2, $3, $4, $5, $6, $7)"};
// Sent by PostgreSQL when (and only if) the transaction commits.
constexpr PgQuery kNotifyActivation{"notify_activation", "SELECT pg_notify($1, $2)"};
constexpr PgQuery kInsertRejection{
    "insert_rejection",
    "INSERT INTO rejections (cell_id, version, reject_time, actor, reason) "
    "VALUES ($1, $2, $3, $4, $5)"};
constexpr PgQuery kListActivations{"list_activations",
                                   "SELECT " HC_PG_ACTIVATION_COLUMNS
                                   " FROM activations WHERE cell_id = $1 AND seq > $2 "
                                   "ORDER BY seq LIMIT $3"};
constexpr PgQuery kListAudit{
    "list_audit",
    "SELECT seq, cell_id, event_time, actor, peer, action, resource, details FROM audit_events "
    "WHERE cell_id = $1 AND seq < $2 ORDER BY seq DESC LIMIT $3"};

std::optional<int64_t> OptionalInt(const pqxx::result& r) {
  if (r.empty()) return std::nullopt;
  return PgInt64(r[0][0]);
}

std::string BigintArray(const std::vector<int64_t>& ids) {
  std::string out = "{";
  for (size_t i = 0; i < ids.size(); ++i) {
    if (i > 0) out += ",";
    out += std::to_string(ids[i]);
  }
  return out + "}";
}

}  // namespace

StatusOr<Calibration> PostgresStore::InsertCalibration(const Calibration& record,
                                                       const std::string& peer,
                                                       const RequestKey& request) {
  Status valid = ValidateCalibration(record);
  if (!valid.ok()) return valid;
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  const Calibration& r = record;
  return Write<Calibration>(CellName(r.cell_id), [&](PgTx& tx) -> StatusOr<Calibration> {
    StatusOr<Cell> cell = PgLockCell(tx, r.cell_id);
    if (!cell.ok()) return cell.status();
    // A concurrent retry of the same solve may have stored it meanwhile.
    StatusOr<std::optional<LoggedRequest>> earlier =
        PgFindLoggedRequest(tx, r.cell_id, RequestMethod::kSolveSession, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return PgSelectCalibration(tx, r.cell_id, (*earlier)->result_key);
    const std::pair<const std::string*, const char*> json_fields[] = {
        {&r.options_json, "options_json"},           {&r.residuals_json, "residuals_json"},
        {&r.uncertainty_json, "uncertainty_json"},   {&r.diagnostics_json, "diagnostics_json"},
        {&r.tool_offsets_json, "tool_offsets_json"},
    };
    for (const auto& [text, field] : json_fields) {
      Status json = CheckJsonField(*text, field);
      if (!json.ok()) return json;
    }
    if (r.session_id.has_value()) {
      StatusOr<Session> s = PgSelectSession(tx, r.cell_id, *r.session_id);
      if (!s.ok()) return s.status();
      const pqxx::result missing =
          tx.Exec(kMissingPoint, r.cell_id, *r.session_id, BigintArray(r.point_ids));
      if (!missing.empty()) {
        return PointNotInSessionError(r.cell_id, *r.session_id, PgInt64(missing[0][0]));
      }
    }
    // Next version, and a create time that never goes backwards.
    int64_t version = 1;
    int64_t now = options_.clock_us();
    const pqxx::result last = tx.Exec(kLastCalibration, r.cell_id);
    if (!last.empty()) {
      version = PgInt64(last[0][0]) + 1;
      now = NotBeforeUs(now, PgInt64(last[0][1]));
    }
    const auto& m = r.b1_R_b2;
    const auto& t = r.b1_t_b2_mm;
    const auto& q = r.quaternion_wxyz;
    const auto& e = r.euler_zyz_deg;
    tx.ExecParams(kInsertCalibration, {ToPgParam(r.cell_id),
                                       ToPgParam(version),
                                       ToPgParam(r.session_id),
                                       ToPgParam(m[0]),
                                       ToPgParam(m[1]),
                                       ToPgParam(m[2]),
                                       ToPgParam(m[3]),
                                       ToPgParam(m[4]),
                                       ToPgParam(m[5]),
                                       ToPgParam(m[6]),
                                       ToPgParam(m[7]),
                                       ToPgParam(m[8]),
                                       ToPgParam(t[0]),
                                       ToPgParam(t[1]),
                                       ToPgParam(t[2]),
                                       ToPgParam(q[0]),
                                       ToPgParam(q[1]),
                                       ToPgParam(q[2]),
                                       ToPgParam(q[3]),
                                       ToPgParam(e[0]),
                                       ToPgParam(e[1]),
                                       ToPgParam(e[2]),
                                       ToPgParam(r.model),
                                       ToPgParam(r.estimator),
                                       ToPgParam(PgTextOrNull{r.options_json}),
                                       ToPgParam(PointIdsJson(r.point_ids)),
                                       ToPgParam(static_cast<int64_t>(r.point_ids.size())),
                                       ToPgParam(r.point_set_sha256),
                                       ToPgParam(PgTextOrNull{r.residuals_json}),
                                       ToPgParam(PgTextOrNull{r.uncertainty_json}),
                                       ToPgParam(PgTextOrNull{r.diagnostics_json}),
                                       ToPgParam(r.solver_summary),
                                       ToPgParam(r.label),
                                       ToPgParam(r.author),
                                       ToPgParam(now),
                                       ToPgParam(PgTextOrNull{r.tool_offsets_json})});
    JsonObject details = JsonObject()
                             .Add("version", version)
                             .Add("session", r.session_id)
                             .Add("estimator", r.estimator)
                             .Add("model", r.model)
                             .Add("points", static_cast<int64_t>(r.point_ids.size()))
                             .Add("label", r.label);
    AddRequestId(details, request);
    PgAppendAudit(tx, {r.cell_id, now, r.author, peer, "CreateCalibration",
                       CalibrationName(r.cell_id, version), details.str()});
    PgLogRequest(tx, r.cell_id, RequestMethod::kSolveSession, request,
                 CalibrationName(r.cell_id, version), version, now);
    return PgSelectCalibration(tx, r.cell_id, version);
  });
}

StatusOr<Calibration> PostgresStore::GetCalibration(const std::string& cell_id, int64_t version) {
  return ReadStatement<Calibration>(CalibrationName(cell_id, version), [&](PgTx& tx) {
    return PgSelectCalibration(tx, cell_id, version);
  });
}

StatusOr<ActiveCalibration> PostgresStore::GetActiveCalibration(const std::string& cell_id,
                                                                std::optional<int64_t> at_time_us) {
  if (!at_time_us.has_value()) {
    // The common call (what a robot program loads): one statement.
    return ReadStatement<ActiveCalibration>(CellName(cell_id),
                                            [&](PgTx& tx) -> StatusOr<ActiveCalibration> {
                                              StatusOr<std::optional<ActiveCalibration>> active =
                                                  PgSelectActiveCalibration(tx, cell_id);
                                              if (!active.ok()) return active.status();
                                              if (active->has_value()) return std::move(**active);
                                              Status cell = PgRequireCell(tx, cell_id);
                                              if (!cell.ok()) return cell;
                                              return NoActiveCalibrationError(cell_id);
                                            });
  }
  return Read<ActiveCalibration>(CellName(cell_id), [&](PgTx& tx) -> StatusOr<ActiveCalibration> {
    Status cell = PgRequireCell(tx, cell_id);
    if (!cell.ok()) return cell;
    const pqxx::result r = tx.Exec(kActiveAt, cell_id, *at_time_us);
    if (r.empty()) return NothingActiveAtError(cell_id, *at_time_us);
    const ActivationEvent event = PgReadActivation(r[0]);
    StatusOr<Calibration> calibration = PgSelectCalibration(tx, cell_id, event.version);
    if (!calibration.ok()) return calibration.status();
    return ActiveCalibration{std::move(*calibration), event};
  });
}

StatusOr<Page<Calibration>> PostgresStore::ListCalibrations(const std::string& cell_id,
                                                            const CalibrationFilter& filter,
                                                            int page_size,
                                                            const std::string& page_token) {
  StatusOr<ListPosition> list =
      StartList(CalibrationListFingerprint(cell_id, filter), page_size, page_token, kMaxInt64);
  if (!list.ok()) return list.status();
  const int64_t below = list->cursor;  // versions < below
  const int state = filter.state.has_value() ? static_cast<int>(*filter.state) : 0;
  // Outside a transaction: the list is one statement (its states and the
  // active version in one snapshot); the version range before it comes from
  // create times, which never change, and the cell check after it (only
  // for an empty page) from a cell, which is never deleted.
  return ReadStatement<Page<Calibration>>(
      CellName(cell_id), [&](PgTx& tx) -> StatusOr<Page<Calibration>> {
        // Create times never decrease with the version, so the time window
        // is a version range, found with two index seeks.
        int64_t lo = 1;
        int64_t hi = below - 1;
        if (filter.since_us.has_value()) {
          const std::optional<int64_t> v =
              OptionalInt(tx.Exec(kFirstVersionAtOrAfter, cell_id, *filter.since_us));
          lo = v.value_or(kMaxInt64);
        }
        if (filter.until_us.has_value()) {
          const std::optional<int64_t> v =
              OptionalInt(tx.Exec(kLastVersionBefore, cell_id, *filter.until_us));
          hi = std::min(hi, v.value_or(0));
        }
        Page<Calibration> page;
        if (lo <= hi) {
          const bool full = filter.view == CalibrationView::kFull;
          for (const pqxx::row& row :
               tx.Exec(kListCalibrations, cell_id, full, lo, hi, state, list->page_size + 1)) {
            if (static_cast<int>(page.items.size()) == list->page_size) {
              page.next_page_token =
                  MakePageToken(list->fingerprint, std::to_string(page.items.back().version));
              break;
            }
            StatusOr<Calibration> c = PgReadCalibration(row);
            if (!c.ok()) return c.status();
            page.items.push_back(std::move(*c));
          }
        }
        if (page.items.empty()) {
          Status cell = PgRequireCell(tx, cell_id);
          if (!cell.ok()) return cell;
        }
        return page;
      });
}

StatusOr<ActivationEvent> PostgresStore::Activate(const std::string& cell_id, int64_t version,
                                                  const std::string& actor,
                                                  const std::string& reason,
                                                  const std::string& peer,
                                                  const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  const std::string name = CalibrationName(cell_id, version);
  return Write<ActivationEvent>("activate " + name, [&](PgTx& tx) -> StatusOr<ActivationEvent> {
    StatusOr<Cell> cell = PgLockCell(tx, cell_id);
    if (!cell.ok()) return cell.status();
    StatusOr<Calibration> target = PgSelectCalibration(tx, cell_id, version);
    if (!target.ok()) return target.status();
    StatusOr<std::optional<LoggedRequest>> earlier =
        PgFindLoggedRequest(tx, cell_id, RequestMethod::kActivateCalibration, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return PgSelectActivation(tx, cell_id, (*earlier)->result_key);
    if (target->state == CalibrationState::kRejected) {
      return RejectedCannotBeActivatedError(cell_id, version);
    }
    if (target->state == CalibrationState::kActive) return AlreadyActiveError(cell_id, version);
    StatusOr<std::optional<ActivationEvent>> latest = PgLatestActivation(tx, cell_id);
    if (!latest.ok()) return latest.status();
    ActivationEvent e;
    e.cell_id = cell_id;
    e.seq = 1;
    e.version = version;
    e.activated_time_us = options_.clock_us();
    e.actor = actor;
    e.reason = reason;
    if (latest->has_value()) {
      const ActivationEvent& prev = **latest;
      e.seq = prev.seq + 1;
      e.activated_time_us = NotBeforeUs(e.activated_time_us, prev.activated_time_us);
      e.previous_version = prev.version;
    }
    tx.Exec(kInsertActivation, e.cell_id, e.seq, e.version, e.activated_time_us, e.actor, e.reason,
            e.previous_version);
    JsonObject details = JsonObject()
                             .Add("version", version)
                             .Add("previous_version", e.previous_version)
                             .Add("sequence", e.seq)
                             .Add("reason", reason);
    AddRequestId(details, request);
    PgAppendAudit(tx, {cell_id, e.activated_time_us, actor, peer, "ActivateCalibration", name,
                       details.str()});
    PgLogRequest(tx, cell_id, RequestMethod::kActivateCalibration, request, name, e.seq,
                 e.activated_time_us);
    tx.Exec(kNotifyActivation, std::string(kPgActivationChannel), cell_id);
    return e;
  });
}

StatusOr<Rejection> PostgresStore::Reject(const std::string& cell_id, int64_t version,
                                          const std::string& actor, const std::string& reason,
                                          const std::string& peer, const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  const std::string name = CalibrationName(cell_id, version);
  return Write<Rejection>("reject " + name, [&](PgTx& tx) -> StatusOr<Rejection> {
    StatusOr<Cell> cell = PgLockCell(tx, cell_id);
    if (!cell.ok()) return cell.status();
    StatusOr<Calibration> target = PgSelectCalibration(tx, cell_id, version);
    if (!target.ok()) return target.status();
    // The same content means the same version: a replay returns its rejection.
    StatusOr<std::optional<LoggedRequest>> earlier =
        PgFindLoggedRequest(tx, cell_id, RequestMethod::kRejectCalibration, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) {
      if (!target->rejection.has_value()) {
        return DataLossError("request_id '" + request.request_id + "' rejected " + name +
                             " but its rejection is missing");
      }
      return *target->rejection;
    }
    if (target->state == CalibrationState::kRejected) return AlreadyRejectedError(cell_id, version);
    if (target->state == CalibrationState::kActive) {
      return ActiveCannotBeRejectedError(cell_id, version);
    }
    Rejection r{cell_id, version, options_.clock_us(), actor, reason};
    tx.Exec(kInsertRejection, r.cell_id, r.version, r.reject_time_us, r.actor, r.reason);
    JsonObject details = JsonObject().Add("version", version).Add("reason", reason);
    AddRequestId(details, request);
    PgAppendAudit(
        tx, {cell_id, r.reject_time_us, actor, peer, "RejectCalibration", name, details.str()});
    PgLogRequest(tx, cell_id, RequestMethod::kRejectCalibration, request, name, version,
                 r.reject_time_us);
    return r;
  });
}

StatusOr<std::vector<ActivationEvent>> PostgresStore::ListActivations(const std::string& cell_id,
                                                                      int64_t after_seq,
                                                                      int limit) {
  StatusOr<int> effective = EffectiveActivationLimit(limit);
  if (!effective.ok()) return effective.status();
  return Read<std::vector<ActivationEvent>>(
      CellName(cell_id), [&](PgTx& tx) -> StatusOr<std::vector<ActivationEvent>> {
        Status cell = PgRequireCell(tx, cell_id);
        if (!cell.ok()) return cell;
        std::vector<ActivationEvent> events;
        for (const pqxx::row& row : tx.Exec(kListActivations, cell_id, after_seq, *effective)) {
          events.push_back(PgReadActivation(row));
        }
        return events;
      });
}

StatusOr<Page<AuditEvent>> PostgresStore::ListAuditEvents(const std::string& cell_id, int page_size,
                                                          const std::string& page_token) {
  StatusOr<ListPosition> list = StartList("audit|" + cell_id, page_size, page_token, kMaxInt64);
  if (!list.ok()) return list.status();
  const int64_t before = list->cursor;
  return Read<Page<AuditEvent>>(CellName(cell_id), [&](PgTx& tx) -> StatusOr<Page<AuditEvent>> {
    Status cell = PgRequireCell(tx, cell_id);
    if (!cell.ok()) return cell;
    Page<AuditEvent> page;
    for (const pqxx::row& row : tx.Exec(kListAudit, cell_id, before, list->page_size + 1)) {
      if (static_cast<int>(page.items.size()) == list->page_size) {
        page.next_page_token =
            MakePageToken(list->fingerprint, std::to_string(page.items.back().seq));
        break;
      }
      AuditEvent e;
      e.seq = PgInt64(row[0]);
      e.cell_id = PgText(row[1]);
      e.time_us = PgInt64(row[2]);
      e.actor = PgText(row[3]);
      e.peer = PgText(row[4]);
      e.action = PgText(row[5]);
      e.resource = PgText(row[6]);
      e.details_json = PgText(row[7]);
      page.items.push_back(std::move(e));
    }
    return page;
  });
}

StatusOr<std::optional<LoggedRequest>> PostgresStore::FindRequest(const std::string& cell_id,
                                                                  RequestMethod method,
                                                                  const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  if (request.request_id.empty()) return std::optional<LoggedRequest>();
  return Read<std::optional<LoggedRequest>>(
      CellName(cell_id), [&](PgTx& tx) -> StatusOr<std::optional<LoggedRequest>> {
        Status cell = PgRequireCell(tx, cell_id);
        if (!cell.ok()) return cell;
        return PgFindLoggedRequest(tx, cell_id, method, request);
      });
}

}  // namespace handclasp::db::internal
