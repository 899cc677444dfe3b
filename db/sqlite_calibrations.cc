// SqliteStore: calibrations, activations, rejections and the audit log.
#include "core/resource_names.h"
#include "db/audit.h"
#include "db/request_log.h"
#include "db/sqlite_queries.h"
#include "db/sqlite_rows.h"
#include "db/sqlite_store.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {

StatusOr<Calibration> SqliteStore::InsertCalibration(const Calibration& record,
                                                     const std::string& peer,
                                                     const RequestKey& request) {
  Status valid = ValidateCalibration(record);
  if (!valid.ok()) return valid;
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  return Write<Calibration>([&](Connection& c) -> StatusOr<Calibration> {
    const Calibration& r = record;
    Status cell = RequireCell(c, r.cell_id);
    if (!cell.ok()) return cell;
    // A concurrent retry of the same solve may have stored it meanwhile.
    StatusOr<std::optional<LoggedRequest>> earlier =
        FindLoggedRequest(c, r.cell_id, RequestMethod::kSolveSession, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return SelectCalibration(c, r.cell_id, (*earlier)->result_key);
    const std::pair<const std::string*, const char*> json_fields[] = {
        {&r.options_json, "options_json"},           {&r.residuals_json, "residuals_json"},
        {&r.uncertainty_json, "uncertainty_json"},   {&r.diagnostics_json, "diagnostics_json"},
        {&r.tool_offsets_json, "tool_offsets_json"},
    };
    for (const auto& [text, field] : json_fields) {
      Status json = CheckJson(c, *text, field);
      if (!json.ok()) return json;
    }
    const std::string ids_json = PointIdsJson(r.point_ids);
    if (r.session_id.has_value()) {
      StatusOr<Session> s = SelectSession(c, r.cell_id, *r.session_id);
      if (!s.ok()) return s.status();
      Status points = RequirePoints(c, r.cell_id, *r.session_id, ids_json);
      if (!points.ok()) return points;
    }
    // Next version, and a create time that never goes backwards.
    int64_t version = 1;
    int64_t now = options_.clock_us();
    {
      StatusOr<StatementRef> last = c.Prepare(internal::kLastCalibrationSql);
      if (!last.ok()) return last.status();
      Status bound = (*last)->BindAll(r.cell_id);
      if (!bound.ok()) return bound;
      StatusOr<bool> row = (*last)->Step();
      if (!row.ok()) return row.status();
      if (*row) {
        version = (*last)->Int64(0) + 1;
        now = NotBeforeUs(now, (*last)->Int64(1));
      }
    }
    StatusOr<StatementRef> st = c.Prepare(
        "INSERT INTO calibrations (cell_id, version, session_id, r11, r12, "
        "r13, r21, r22, r23, r31, r32, r33, tx, ty, tz, qw, qx, qy, qz, "
        "euler_z1_deg, euler_y_deg, euler_z2_deg, model, estimator, "
        "options, point_ids, point_count, point_set_sha256, residuals, "
        "uncertainty, diagnostics, solver_summary, label, author, "
        "create_time, tool_offsets) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, "
        "?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24, "
        "?25, ?26, ?27, ?28, ?29, ?30, ?31, ?32, ?33, ?34, ?35, ?36)");
    if (!st.ok()) return st.status();
    const auto& m = r.b1_R_b2;
    const auto& t = r.b1_t_b2_mm;
    const auto& q = r.quaternion_wxyz;
    const auto& e = r.euler_zyz_deg;
    Status bound = (*st)->BindAll(
        r.cell_id, version, r.session_id, m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8],
        t[0], t[1], t[2], q[0], q[1], q[2], q[3], e[0], e[1], e[2], r.model, r.estimator,
        TextOrNull{r.options_json}, ids_json, static_cast<int64_t>(r.point_ids.size()),
        r.point_set_sha256, TextOrNull{r.residuals_json}, TextOrNull{r.uncertainty_json},
        TextOrNull{r.diagnostics_json}, r.solver_summary, r.label, r.author, now,
        TextOrNull{r.tool_offsets_json});
    if (!bound.ok()) return bound;
    Status run = (*st)->Run();
    if (!run.ok()) {
      return run.Annotated(CalibrationName(r.cell_id, version));
    }
    JsonObject details = JsonObject()
                             .Add("version", version)
                             .Add("session", r.session_id)
                             .Add("estimator", r.estimator)
                             .Add("model", r.model)
                             .Add("points", static_cast<int64_t>(r.point_ids.size()))
                             .Add("label", r.label);
    AddRequestId(details, request);
    Status audit = AppendAudit(c, {r.cell_id, now, r.author, peer, "CreateCalibration",
                                   CalibrationName(r.cell_id, version), details.str()});
    if (!audit.ok()) return audit;
    Status logged = LogRequest(c, r.cell_id, RequestMethod::kSolveSession, request,
                               CalibrationName(r.cell_id, version), version, now);
    if (!logged.ok()) return logged;
    return SelectCalibration(c, r.cell_id, version);
  });
}

StatusOr<Calibration> SqliteStore::GetCalibration(const std::string& cell_id, int64_t version) {
  return Read<Calibration>([&](Connection& c) -> StatusOr<Calibration> {
    return SelectCalibration(c, cell_id, version);
  });
}

StatusOr<ActiveCalibration> SqliteStore::GetActiveCalibration(const std::string& cell_id,
                                                              std::optional<int64_t> at_time_us) {
  return Read<ActiveCalibration>([&](Connection& c) -> StatusOr<ActiveCalibration> {
    Status cell = RequireCell(c, cell_id);
    if (!cell.ok()) return cell;
    std::optional<ActivationEvent> event;
    if (!at_time_us.has_value()) {
      StatusOr<std::optional<ActivationEvent>> latest = LatestActivation(c, cell_id);
      if (!latest.ok()) return latest.status();
      event = std::move(*latest);
      if (!event.has_value()) {
        return NoActiveCalibrationError(cell_id);
      }
    } else {
      StatusOr<StatementRef> st = c.Prepare(internal::kActiveAtSql);
      if (!st.ok()) return st.status();
      Status bound = (*st)->BindAll(cell_id, *at_time_us);
      if (!bound.ok()) return bound;
      StatusOr<bool> row = (*st)->Step();
      if (!row.ok()) return row.status();
      if (!*row) {
        return NothingActiveAtError(cell_id, *at_time_us);
      }
      event = ReadActivation(**st);
      Status columns = (*st)->CheckColumns();
      if (!columns.ok()) return columns;
    }
    StatusOr<Calibration> calibration = SelectCalibration(c, cell_id, event->version);
    if (!calibration.ok()) return calibration.status();
    return ActiveCalibration{std::move(*calibration), std::move(*event)};
  });
}

StatusOr<Page<Calibration>> SqliteStore::ListCalibrations(const std::string& cell_id,
                                                          const CalibrationFilter& filter,
                                                          int page_size,
                                                          const std::string& page_token) {
  StatusOr<ListPosition> list =
      StartList(CalibrationListFingerprint(cell_id, filter), page_size, page_token, kMaxInt64);
  if (!list.ok()) return list.status();
  const int64_t below = list->cursor;  // versions < below
  const int state = filter.state.has_value() ? static_cast<int>(*filter.state) : 0;
  return Read<Page<Calibration>>([&](Connection& c) -> StatusOr<Page<Calibration>> {
    Status cell = RequireCell(c, cell_id);
    if (!cell.ok()) return cell;
    // Create times never decrease with the version, so the time
    // window is a version range, found with two index seeks.
    int64_t lo = 1;
    int64_t hi = below - 1;
    if (filter.since_us.has_value()) {
      StatusOr<std::optional<int64_t>> v = FirstVersionAtOrAfter(c, cell_id, *filter.since_us);
      if (!v.ok()) return v.status();
      lo = v->has_value() ? **v : kMaxInt64;
    }
    if (filter.until_us.has_value()) {
      StatusOr<std::optional<int64_t>> v = LastVersionBefore(c, cell_id, *filter.until_us);
      if (!v.ok()) return v.status();
      hi = std::min(hi, v->has_value() ? **v : int64_t{0});
    }
    Page<Calibration> page;
    if (lo > hi) return page;
    StatusOr<std::optional<int64_t>> active = ActiveVersion(c, cell_id);
    if (!active.ok()) return active.status();
    StatusOr<StatementRef> st = c.Prepare(internal::kListCalibrationsSql);
    if (!st.ok()) return st.status();
    const int full = filter.view == CalibrationView::kFull ? 1 : 0;
    Status bound = (*st)->BindAll(cell_id, *active, full, lo, hi, state, list->page_size + 1);
    if (!bound.ok()) return bound;
    return CollectPage<Calibration>(
        **st, list->page_size, &page, ReadCalibration, [&](const Calibration& last) {
          return MakePageToken(list->fingerprint, std::to_string(last.version));
        });
  });
}

StatusOr<ActivationEvent> SqliteStore::Activate(const std::string& cell_id, int64_t version,
                                                const std::string& actor, const std::string& reason,
                                                const std::string& peer,
                                                const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  return Write<ActivationEvent>([&](Connection& c) -> StatusOr<ActivationEvent> {
    StatusOr<Calibration> target = SelectCalibration(c, cell_id, version);
    if (!target.ok()) return target.status();
    StatusOr<std::optional<LoggedRequest>> earlier =
        FindLoggedRequest(c, cell_id, RequestMethod::kActivateCalibration, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return SelectActivation(c, cell_id, (*earlier)->result_key);
    if (target->state == CalibrationState::kRejected) {
      return RejectedCannotBeActivatedError(cell_id, version);
    }
    if (target->state == CalibrationState::kActive) {
      return AlreadyActiveError(cell_id, version);
    }
    StatusOr<std::optional<ActivationEvent>> latest = LatestActivation(c, cell_id);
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
    StatusOr<StatementRef> st = c.Prepare("INSERT INTO activations (" HC_ACTIVATION_COLUMNS
                                          ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(e.cell_id, e.seq, e.version, e.activated_time_us, e.actor,
                                  e.reason, e.previous_version);
    if (!bound.ok()) return bound;
    Status run = (*st)->Run();
    if (!run.ok()) {
      return run.Annotated("activate " + CalibrationName(cell_id, version));
    }
    JsonObject details = JsonObject()
                             .Add("version", version)
                             .Add("previous_version", e.previous_version)
                             .Add("sequence", e.seq)
                             .Add("reason", reason);
    AddRequestId(details, request);
    Status audit = AppendAudit(c, {cell_id, e.activated_time_us, actor, peer, "ActivateCalibration",
                                   CalibrationName(cell_id, version), details.str()});
    if (!audit.ok()) return audit;
    Status logged = LogRequest(c, cell_id, RequestMethod::kActivateCalibration, request,
                               CalibrationName(cell_id, version), e.seq, e.activated_time_us);
    if (!logged.ok()) return logged;
    return e;
  });
}

StatusOr<Rejection> SqliteStore::Reject(const std::string& cell_id, int64_t version,
                                        const std::string& actor, const std::string& reason,
                                        const std::string& peer, const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  return Write<Rejection>([&](Connection& c) -> StatusOr<Rejection> {
    StatusOr<Calibration> target = SelectCalibration(c, cell_id, version);
    if (!target.ok()) return target.status();
    // The same content means the same version: a replay returns its rejection.
    StatusOr<std::optional<LoggedRequest>> earlier =
        FindLoggedRequest(c, cell_id, RequestMethod::kRejectCalibration, request);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) {
      if (!target->rejection.has_value()) {
        return DataLossError("request_id '" + request.request_id + "' rejected " +
                             CalibrationName(cell_id, version) + " but its rejection is missing");
      }
      return *target->rejection;
    }
    if (target->state == CalibrationState::kRejected) {
      return AlreadyRejectedError(cell_id, version);
    }
    if (target->state == CalibrationState::kActive) {
      return ActiveCannotBeRejectedError(cell_id, version);
    }
    Rejection r{cell_id, version, options_.clock_us(), actor, reason};
    StatusOr<StatementRef> st = c.Prepare(
        "INSERT INTO rejections (cell_id, version, reject_time, actor, "
        "reason) VALUES (?1, ?2, ?3, ?4, ?5)");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(r.cell_id, r.version, r.reject_time_us, r.actor, r.reason);
    if (!bound.ok()) return bound;
    Status run = (*st)->Run();
    if (!run.ok()) {
      return run.Annotated("reject " + CalibrationName(cell_id, version));
    }
    JsonObject details = JsonObject().Add("version", version).Add("reason", reason);
    AddRequestId(details, request);
    Status audit = AppendAudit(c, {cell_id, r.reject_time_us, actor, peer, "RejectCalibration",
                                   CalibrationName(cell_id, version), details.str()});
    if (!audit.ok()) return audit;
    Status logged = LogRequest(c, cell_id, RequestMethod::kRejectCalibration, request,
                               CalibrationName(cell_id, version), version, r.reject_time_us);
    if (!logged.ok()) return logged;
    return r;
  });
}

StatusOr<std::vector<ActivationEvent>> SqliteStore::ListActivations(const std::string& cell_id,
                                                                    int64_t after_seq, int limit) {
  StatusOr<int> effective = EffectiveActivationLimit(limit);
  if (!effective.ok()) return effective.status();
  limit = *effective;
  return Read<std::vector<ActivationEvent>>(
      [&](Connection& c) -> StatusOr<std::vector<ActivationEvent>> {
        Status cell = RequireCell(c, cell_id);
        if (!cell.ok()) return cell;
        StatusOr<StatementRef> st = c.Prepare("SELECT " HC_ACTIVATION_COLUMNS
                                              " FROM activations WHERE cell_id = ?1 AND seq > ?2 "
                                              "ORDER BY seq LIMIT ?3");
        if (!st.ok()) return st.status();
        Status bound = (*st)->BindAll(cell_id, after_seq, limit);
        if (!bound.ok()) return bound;
        std::vector<ActivationEvent> events;
        while (true) {
          StatusOr<bool> row = (*st)->Step();
          if (!row.ok()) return row.status();
          if (!*row) break;
          events.push_back(ReadActivation(**st));
        }
        Status columns = (*st)->CheckColumns();
        if (!columns.ok()) return columns;
        return events;
      });
}

StatusOr<Page<AuditEvent>> SqliteStore::ListAuditEvents(const std::string& cell_id, int page_size,
                                                        const std::string& page_token) {
  StatusOr<ListPosition> list = StartList("audit|" + cell_id, page_size, page_token, kMaxInt64);
  if (!list.ok()) return list.status();
  const int64_t before = list->cursor;
  return Read<Page<AuditEvent>>([&](Connection& c) -> StatusOr<Page<AuditEvent>> {
    Status cell = RequireCell(c, cell_id);
    if (!cell.ok()) return cell;
    StatusOr<StatementRef> st = c.Prepare(
        "SELECT seq, cell_id, event_time, actor, peer, action, "
        "resource, details FROM audit_events "
        "WHERE cell_id = ?1 AND seq < ?2 ORDER BY seq DESC LIMIT ?3");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell_id, before, list->page_size + 1);
    if (!bound.ok()) return bound;
    Page<AuditEvent> page;
    return CollectPage<AuditEvent>(
        **st, list->page_size, &page,
        [](internal::Statement& r) -> StatusOr<AuditEvent> {
          AuditEvent e;
          e.seq = r.Int64(0);
          e.cell_id = r.Text(1);
          e.time_us = r.Int64(2);
          e.actor = r.Text(3);
          e.peer = r.Text(4);
          e.action = r.Text(5);
          e.resource = r.Text(6);
          e.details_json = r.Text(7);
          return e;
        },
        [&](const AuditEvent& last) {
          return MakePageToken(list->fingerprint, std::to_string(last.seq));
        });
  });
}

StatusOr<std::optional<LoggedRequest>> SqliteStore::FindRequest(const std::string& cell_id,
                                                                RequestMethod method,
                                                                const RequestKey& request) {
  Status key = CheckRequestKey(request);
  if (!key.ok()) return key;
  if (request.request_id.empty()) return std::optional<LoggedRequest>();
  return Read<std::optional<LoggedRequest>>(
      [&](Connection& c) -> StatusOr<std::optional<LoggedRequest>> {
        Status cell = RequireCell(c, cell_id);
        if (!cell.ok()) return cell;
        return FindLoggedRequest(c, cell_id, method, request);
      });
}

}  // namespace handclasp::db::internal
