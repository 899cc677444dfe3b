#include "server/convert.h"

#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/time_util.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <system_error>

#include "core/model.h"
#include "core/resource_names.h"
#include "server/status_map.h"

namespace handclasp::server {

using google::protobuf::util::TimeUtil;

void ToTimestamp(int64_t time_us, google::protobuf::Timestamp* out) {
  *out = TimeUtil::MicrosecondsToTimestamp(time_us);
}

std::string FromTimestamp(const google::protobuf::Timestamp& ts, int64_t* time_us) {
  if (ts.seconds() < TimeUtil::kTimestampMinSeconds ||
      ts.seconds() > TimeUtil::kTimestampMaxSeconds || ts.nanos() < 0 || ts.nanos() > 999'999'999) {
    return "timestamp out of range (0001-01-01 .. 9999-12-31, nanos 0..1e9-1)";
  }
  *time_us = TimeUtil::TimestampToMicroseconds(ts);
  return {};
}

std::array<double, 3> FromVector3(const v1::Vector3& v) { return {v.x(), v.y(), v.z()}; }

void ToVector3(const std::array<double, 3>& a, v1::Vector3* out) {
  out->set_x(a[0]);
  out->set_y(a[1]);
  out->set_z(a[2]);
}

v1::CalibrationState ToProtoState(db::CalibrationState state) {
  switch (state) {
    case db::CalibrationState::kCandidate:
      return v1::CANDIDATE;
    case db::CalibrationState::kActive:
      return v1::ACTIVE;
    case db::CalibrationState::kSuperseded:
      return v1::SUPERSEDED;
    case db::CalibrationState::kRejected:
      return v1::REJECTED;
  }
  return v1::CALIBRATION_STATE_UNSPECIFIED;
}

std::optional<db::CalibrationState> FromProtoState(v1::CalibrationState state) {
  switch (state) {
    case v1::CANDIDATE:
      return db::CalibrationState::kCandidate;
    case v1::ACTIVE:
      return db::CalibrationState::kActive;
    case v1::SUPERSEDED:
      return db::CalibrationState::kSuperseded;
    case v1::REJECTED:
      return db::CalibrationState::kRejected;
    default:
      return std::nullopt;
  }
}

namespace {

void ToProtoRobot(const db::Robot& robot, v1::Robot* out) {
  out->set_display_name(robot.name);
  out->set_model(robot.model);
  out->set_mount(robot.mount);
  ToVector3(robot.tool_offset_mm, out->mutable_tool_offset_mm());
}

void PoseFromJson(const std::string& json, v1::Pose* out) {
  if (json.empty()) return;
  JsonToMessage(json, out);
}

v1::Estimator EstimatorFromName(const std::string& name) {
  if (name == "paper") return v1::PAPER;
  if (name == "optimal") return v1::OPTIMAL;
  if (name == "robust") return v1::ROBUST;
  if (name == "auto") return v1::AUTO;
  return v1::ESTIMATOR_UNSPECIFIED;
}

void FillModelInfo(const std::string& model_name, const v1::SolveOptions& options,
                   v1::ModelInfo* out) {
  out->set_name(model_name);
  const std::string base = model_name.substr(0, model_name.find('@'));
  std::optional<double> tilt;
  if (options.has_tilt_deg_override()) tilt = options.tilt_deg_override();
  auto model = handclasp::ParseModel(base, tilt);
  if (!model.ok()) return;
  out->set_robot1_mount(MountName(model->mount1));
  out->set_robot2_mount(MountName(model->mount2));
  out->set_rotation_family(model->family.Describe());
  if (model->tilt_deg) out->set_tilt_deg(*model->tilt_deg);
}

}  // namespace

v1::Cell ToProto(const db::Cell& cell) {
  v1::Cell out;
  out.set_name(CellName(cell.id));
  out.set_display_name(cell.display_name);
  out.set_description(cell.description);
  out.set_created_by(cell.created_by);
  ToProtoRobot(cell.robot1, out.mutable_robot1());
  ToProtoRobot(cell.robot2, out.mutable_robot2());
  ToTimestamp(cell.create_time_us, out.mutable_create_time());
  return out;
}

v1::Session ToProto(const db::Session& session) {
  v1::Session out;
  out.set_name(SessionName(session.cell_id, session.id));
  out.set_state(session.state == db::SessionState::kOpen ? v1::Session::OPEN : v1::Session::CLOSED);
  out.set_robot1_mount(session.mount1);
  out.set_robot2_mount(session.mount2);
  ToVector3(session.tool_offset1_mm, out.mutable_robot1_tool_offset_mm());
  ToVector3(session.tool_offset2_mm, out.mutable_robot2_tool_offset_mm());
  out.set_opened_by(session.opened_by);
  out.set_description(session.description);
  ToTimestamp(session.open_time_us, out.mutable_create_time());
  if (session.close_time_us) {
    ToTimestamp(*session.close_time_us, out.mutable_close_time());
  }
  out.set_point_count(session.point_count);
  out.set_excluded_count(session.excluded_count);
  out.set_closed_by(session.closed_by);
  return out;
}

v1::Point ToProto(const db::Point& point) {
  v1::Point out;
  out.set_name(PointName(point.cell_id, point.session_id, point.id));
  ToVector3(point.p1_mm, out.mutable_b1_p_mm());
  ToVector3(point.p2_mm, out.mutable_b2_p_mm());
  PoseFromJson(point.raw_pose1_json, out.mutable_robot1_pose());
  PoseFromJson(point.raw_pose2_json, out.mutable_robot2_pose());
  if (point.raw_pose1_json.empty()) out.clear_robot1_pose();
  if (point.raw_pose2_json.empty()) out.clear_robot2_pose();
  out.set_source(point.source);
  ToTimestamp(point.create_time_us, out.mutable_create_time());
  out.set_request_id(point.request_id);
  out.set_excluded(point.excluded);
  out.set_exclude_reason(point.exclusion_reason);
  out.set_actor(point.actor);
  out.set_excluded_by(point.excluded_by);
  if (point.excluded) {
    ToTimestamp(point.exclusion_time_us, out.mutable_exclude_time());
  }
  return out;
}

v1::Calibration ToProto(const db::Calibration& c) {
  v1::Calibration out;
  out.set_name(CalibrationName(c.cell_id, c.version));
  out.set_version(c.version);
  if (c.session_id) out.set_session(SessionName(c.cell_id, *c.session_id));
  out.set_state(ToProtoState(c.state));
  v1::Rotation* rot = out.mutable_b1_r_b2();
  for (double v : c.b1_R_b2) rot->add_matrix_row_major(v);
  rot->mutable_quaternion_wxyz()->set_w(c.quaternion_wxyz[0]);
  rot->mutable_quaternion_wxyz()->set_x(c.quaternion_wxyz[1]);
  rot->mutable_quaternion_wxyz()->set_y(c.quaternion_wxyz[2]);
  rot->mutable_quaternion_wxyz()->set_z(c.quaternion_wxyz[3]);
  rot->mutable_euler_zyz()->set_phi_deg(c.euler_zyz_deg[0]);
  rot->mutable_euler_zyz()->set_theta_deg(c.euler_zyz_deg[1]);
  rot->mutable_euler_zyz()->set_psi_deg(c.euler_zyz_deg[2]);
  ToVector3(c.b1_t_b2_mm, out.mutable_b1_t_b2_mm());
  if (!c.options_json.empty()) JsonToMessage(c.options_json, out.mutable_options());
  FillModelInfo(c.model, out.options(), out.mutable_model());
  out.set_estimator(EstimatorFromName(c.estimator));
  if (c.session_id) {
    for (int64_t id : c.point_ids) {
      out.mutable_point_set()->add_points(PointName(c.cell_id, *c.session_id, id));
    }
  }
  out.mutable_point_set()->set_sha256(c.point_set_sha256);

  if (!c.residuals_json.empty()) {
    const nlohmann::json residuals = nlohmann::json::parse(c.residuals_json, nullptr, false);
    if (residuals.is_array()) {
      for (const auto& r : residuals) {
        if (!r.is_object()) continue;
        v1::PointResidual* pr = out.add_residuals();
        pr->set_point(r.value("point", std::string()));
        const auto v = r.value("residual_mm", std::array<double, 3>{0, 0, 0});
        ToVector3(v, pr->mutable_residual_mm());
        pr->set_norm_mm(r.value("norm_mm", 0.0));
      }
    }
  }
  if (!c.uncertainty_json.empty()) {
    JsonToMessage(c.uncertainty_json, out.mutable_uncertainty());
  }
  if (!c.diagnostics_json.empty()) {
    JsonToMessage(c.diagnostics_json, out.mutable_diagnostics());
  }
  if (!c.tool_offsets_json.empty()) {
    const nlohmann::json tools = nlohmann::json::parse(c.tool_offsets_json, nullptr, false);
    if (tools.is_array()) {
      for (const auto& t : tools) JsonToMessage(t.dump(), out.add_tool_offsets());
    }
  }
  if (!c.solver_summary.empty()) {
    // Stored as protobuf JSON of the summary plus the fit statistics.
    const nlohmann::json summary = nlohmann::json::parse(c.solver_summary, nullptr, false);
    if (summary.is_object()) {
      if (summary.contains("solver")) {
        JsonToMessage(summary["solver"].dump(), out.mutable_solver_summary());
      }
      out.set_rss_mm2(summary.value("rss_mm2", 0.0));
      out.set_rms_mm(summary.value("rms_mm", 0.0));
      out.set_max_residual_mm(summary.value("max_residual_mm", 0.0));
      out.set_free_parameters(summary.value("free_parameters", 0));
      out.set_points_used(summary.value("points_used", 0));
    } else {
      out.mutable_solver_summary()->set_report(c.solver_summary);
    }
  }
  out.set_author(c.author);
  ToTimestamp(c.create_time_us, out.mutable_create_time());
  out.set_label(c.label);
  if (c.rejection) {
    ToTimestamp(c.rejection->reject_time_us, out.mutable_rejection()->mutable_reject_time());
    out.mutable_rejection()->set_actor(c.rejection->actor);
    out.mutable_rejection()->set_reason(c.rejection->reason);
  }
  return out;
}

v1::ActivationEvent ToProto(const db::ActivationEvent& event) {
  v1::ActivationEvent out;
  out.set_cell(CellName(event.cell_id));
  out.set_calibration(CalibrationName(event.cell_id, event.version));
  out.set_version(event.version);
  out.set_previous_version(event.previous_version.value_or(0));
  out.set_actor(event.actor);
  out.set_reason(event.reason);
  ToTimestamp(event.activated_time_us, out.mutable_event_time());
  out.set_sequence(event.seq);
  return out;
}

std::string MessageToJsonOrEmpty(const google::protobuf::Message& message) {
  if (message.ByteSizeLong() == 0) return {};
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  std::string json;
  if (!google::protobuf::util::MessageToJsonString(message, &json, options).ok()) {
    return {};
  }
  return json;
}

bool JsonToMessage(const std::string& json, google::protobuf::Message* message) {
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = true;
  return google::protobuf::util::JsonStringToMessage(json, message, options).ok();
}

namespace {

// Appends `v` as a JSON number: the shortest text that reads back as the
// same double (what nlohmann::json writes too); non-finite values, which
// JSON has no number for, as null.
void AppendJsonNumber(double v, std::string* out) {
  if (!std::isfinite(v)) {
    *out += "null";
    return;
  }
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  out->append(buf, ec == std::errc() ? end : buf);
}

// Appends `s` as a JSON string: quotes, backslashes and control characters
// escaped (point names are the server's own ASCII names; this keeps any other
// text valid JSON too).
void AppendJsonString(std::string_view s, std::string* out) {
  *out += '"';
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      *out += '\\';
      *out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", static_cast<unsigned>(c));
      *out += buf;
    } else {
      *out += c;
    }
  }
  *out += '"';
}

}  // namespace

// Written by hand, not through nlohmann::json: a DOM of 100,000 residual
// objects took about 0.5 s of a 100,000-point SolveSession; this is one pass
// into one reserved string. The reader (ToProto above) parses it as before.
std::string ResidualsToJson(
    const google::protobuf::RepeatedPtrField<v1::PointResidual>& residuals) {
  std::string json;
  json.reserve(static_cast<size_t>(residuals.size()) * 160 + 2);
  json += '[';
  bool first = true;
  for (const auto& r : residuals) {
    if (!first) json += ',';
    first = false;
    json += "{\"norm_mm\":";
    AppendJsonNumber(r.norm_mm(), &json);
    json += ",\"point\":";
    AppendJsonString(r.point(), &json);
    json += ",\"residual_mm\":[";
    AppendJsonNumber(r.residual_mm().x(), &json);
    json += ',';
    AppendJsonNumber(r.residual_mm().y(), &json);
    json += ',';
    AppendJsonNumber(r.residual_mm().z(), &json);
    json += "]}";
  }
  json += ']';
  return json;
}

v1::AuditEvent ToProto(const db::AuditEvent& event) {
  v1::AuditEvent out;
  out.set_sequence(event.seq);
  out.set_cell("cells/" + event.cell_id);
  ToTimestamp(event.time_us, out.mutable_event_time());
  out.set_actor(event.actor);
  out.set_peer(event.peer);
  out.set_action(event.action);
  out.set_resource(event.resource);
  out.set_details_json(event.details_json);
  return out;
}

v1::AddPointsResponse AddPointsResponseOf(const v1::AddPointsRequest& request,
                                          const std::string& cell_id, int64_t session_id,
                                          const db::AddPointsResult& added,
                                          const std::string& source, const std::string& actor) {
  v1::AddPointsResponse response;
  for (int i = 0; i < request.points_size(); ++i) {
    v1::Point* out = response.add_points();
    out->set_name(PointName(cell_id, session_id, added.point_ids[i]));
    *out->mutable_b1_p_mm() = request.points(i).b1_p_mm();
    *out->mutable_b2_p_mm() = request.points(i).b2_p_mm();
    if (request.points(i).has_robot1_pose()) {
      *out->mutable_robot1_pose() = request.points(i).robot1_pose();
    }
    if (request.points(i).has_robot2_pose()) {
      *out->mutable_robot2_pose() = request.points(i).robot2_pose();
    }
    out->set_source(source);
    out->set_request_id(request.request_id());
    out->set_actor(actor);
  }
  response.set_replayed(added.replayed);
  return response;
}

v1::ToolOffsetEstimate ToProto(const ToolEstimate& t) {
  v1::ToolOffsetEstimate out;
  out.set_robot(t.robot);
  const auto set = [](const Eigen::Vector3d& v, v1::Vector3* to) {
    to->set_x(v.x());
    to->set_y(v.y());
    to->set_z(v.z());
  };
  set(t.nominal_mm, out.mutable_nominal_mm());
  set(t.offset_mm, out.mutable_offset_mm());
  for (int i = 0; i < 3; ++i) out.add_ci95_mm(t.ci95_mm[i]);
  out.set_prior_sigma_mm(t.prior_sigma_mm.value_or(0.0));
  out.set_orientation_spread_deg(t.orientation_spread_deg);
  for (const ToolDirection& d : t.directions) {
    v1::ToolDirection* dir = out.add_directions();
    set(d.axis_flange, dir->mutable_axis_flange());
    dir->set_sigma_mm(d.sigma_mm);
    dir->set_spread_deg(d.spread_deg);
    dir->set_observability(d.observability == Observability::kGood   ? "good"
                           : d.observability == Observability::kWeak ? "weak"
                                                                     : "not observable");
  }
  return out;
}

std::string ToolOffsetsToJson(const std::vector<ToolEstimate>& tools) {
  if (tools.empty()) return "";
  std::string json = "[";
  for (size_t i = 0; i < tools.size(); ++i) {
    if (i > 0) json += ",";
    const std::string one = MessageToJsonOrEmpty(ToProto(tools[i]));
    json += one.empty() ? "{}" : one;
  }
  return json + "]";
}

v1::Uncertainty ToProto(const Uncertainty& u) {
  v1::Uncertainty uncertainty;
  for (int i = 0; i < 3; ++i) {
    uncertainty.add_translation_ci95_mm(u.translation_ci95_mm(i));
  }
  uncertainty.set_rotation_ci95_deg(u.rotation_ci95_deg);
  uncertainty.set_sigma_mm(u.residual_sigma_mm);
  uncertainty.set_degrees_of_freedom(u.dof);
  uncertainty.set_source(u.source);
  return uncertainty;
}

v1::Diagnostics DiagnosticsToProto(const Solution& sol, const std::vector<std::string>& names) {
  v1::Diagnostics diagnostics;
  for (int index : sol.outliers) {
    if (index >= 0 && index < static_cast<int>(names.size())) {
      diagnostics.add_outliers(names[index]);
    }
  }
  for (const auto& w : sol.warnings) diagnostics.add_warnings(InApiTerms(w));
  diagnostics.set_redundancy(sol.diagnostics.redundancy);
  diagnostics.set_condition_number(sol.diagnostics.condition_number);
  if (sol.diagnostics.weakest_direction) {
    diagnostics.set_weakest_direction(*sol.diagnostics.weakest_direction);
  }
  if (const auto& check = sol.diagnostics.installation_check) {
    v1::InstallationCheck* out = diagnostics.mutable_installation_check();
    out->set_declared_tilt_deg(check->declared_tilt_deg);
    out->set_estimated_tilt_deg(check->estimated_tilt_deg);
    out->set_ci95_deg(check->ci95_deg);
    out->set_consistent(check->consistent);
  }
  if (sol.robust) {
    diagnostics.set_robust_scale_mm(sol.robust->scale_mm);
    diagnostics.set_robust_threshold_mm(sol.robust->threshold_mm);
  }
  return diagnostics;
}

v1::SolverSummary ToProto(const SolverSummary& s) {
  v1::SolverSummary summary;
  summary.set_method(s.method);
  summary.set_iterations(s.iterations);
  summary.set_converged(s.converged);
  summary.set_initial_cost_mm2(s.initial_cost);
  summary.set_final_cost_mm2(s.final_cost);
  summary.set_report(s.report);
  return summary;
}

}  // namespace handclasp::server
