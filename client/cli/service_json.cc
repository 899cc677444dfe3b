#include "client/cli/service_json.h"

#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <map>

#include "client/cli/service_status.h"
#include "client/cli/solve_command.h"
#include "core/model.h"

namespace handclasp::cli {
namespace {

using google::protobuf::util::TimeUtil;

bool IsSet(const google::protobuf::Timestamp& ts) { return ts.seconds() != 0 || ts.nanos() != 0; }

nlohmann::json ProtoJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string text;
  if (!google::protobuf::util::MessageToJsonString(message, &text, options).ok()) {
    return nlohmann::json::object();
  }
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded()) return nlohmann::json::object();
  // Proto JSON writes int64 as strings; these counts are numbers for scripts.
  for (const char* key : {"point_count", "excluded_count"}) {
    if (j.contains(key) && j[key].is_string()) {
      j[key] = std::stoll(j[key].get<std::string>());
    }
  }
  return j;
}

EstimatorKind KindOf(v1::Estimator estimator) {
  switch (estimator) {
    case v1::PAPER:
      return EstimatorKind::kPaper;
    case v1::ROBUST:
      return EstimatorKind::kRobust;
    case v1::AUTO:
    case v1::ESTIMATOR_UNSPECIFIED:  // the API's default is AUTO
      return EstimatorKind::kAuto;
    default:
      return EstimatorKind::kOptimal;
  }
}

Eigen::Vector3d ToEigen(const v1::Vector3& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

std::string LastSegment(const std::string& name) {
  const size_t slash = name.rfind('/');
  return slash == std::string::npos ? name : name.substr(slash + 1);
}

nlohmann::json TimeJson(const google::protobuf::Timestamp& ts) {
  if (!IsSet(ts)) return nullptr;
  return TimeUtil::ToString(ts);
}

std::string LocalTime(const google::protobuf::Timestamp& ts) {
  if (!IsSet(ts)) return "-";
  const std::time_t seconds = static_cast<std::time_t>(ts.seconds());
  std::tm local{};
  localtime_r(&seconds, &local);
  char text[64];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%S", &local);
  char offset[16];
  std::strftime(offset, sizeof(offset), "%z", &local);  // +0200
  std::string zone = offset;
  if (zone.size() == 5) zone.insert(3, ":");
  return std::string(text) + zone;
}

std::string StateName(v1::CalibrationState state) {
  switch (state) {
    case v1::CANDIDATE:
      return "CANDIDATE";
    case v1::ACTIVE:
      return "ACTIVE";
    case v1::SUPERSEDED:
      return "SUPERSEDED";
    case v1::REJECTED:
      return "REJECTED";
    default:
      return "";
  }
}

ToolEstimate ToolFromProto(const v1::ToolOffsetEstimate& t) {
  ToolEstimate out;
  out.robot = t.robot();
  out.nominal_mm = ToEigen(t.nominal_mm());
  out.offset_mm = ToEigen(t.offset_mm());
  for (int i = 0; i < 3 && i < t.ci95_mm_size(); ++i) out.ci95_mm[i] = t.ci95_mm(i);
  if (t.prior_sigma_mm() > 0) out.prior_sigma_mm = t.prior_sigma_mm();
  out.orientation_spread_deg = t.orientation_spread_deg();
  for (const v1::ToolDirection& d : t.directions()) {
    ToolDirection dir;
    dir.axis_flange = ToEigen(d.axis_flange());
    dir.sigma_mm = d.sigma_mm();
    dir.spread_deg = d.spread_deg();
    dir.observability = d.observability() == "weak"             ? Observability::kWeak
                        : d.observability() == "not observable" ? Observability::kNotObservable
                                                                : Observability::kGood;
    if (dir.observability == Observability::kNotObservable) {
      out.unobservable_axes.push_back(dir.axis_flange);
    }
    out.directions.push_back(dir);
  }
  return out;
}

Solution SolutionFromCalibration(const v1::Calibration& c) {
  Solution s;
  const auto& m = c.b1_r_b2().matrix_row_major();
  if (m.size() == 9) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) s.b1_R_b2(i, j) = m[3 * i + j];
    }
  }
  s.b1_t_b2_mm = ToEigen(c.b1_t_b2_mm());
  for (const v1::ToolOffsetEstimate& t : c.tool_offsets()) s.tools.push_back(ToolFromProto(t));
  for (const auto& r : c.residuals()) s.residuals_mm.push_back(r.norm_mm());
  s.rss_mm2 = c.rss_mm2();
  s.rms_mm = c.rms_mm();
  s.max_residual_mm = c.max_residual_mm();
  s.free_parameters = c.free_parameters();
  s.points_used = c.points_used();

  // The model as the server parsed it: the mount pair (the name before any
  // "@tilt") with the tilt override of the options.
  const std::string base = c.model().name().substr(0, c.model().name().find('@'));
  std::optional<double> tilt;
  if (c.options().has_tilt_deg_override()) tilt = c.options().tilt_deg_override();
  auto model = ParseModel(base, tilt);
  if (model.ok()) {
    s.model = *model;
  } else {
    s.model.name = c.model().name();
    if (c.model().has_tilt_deg()) s.model.tilt_deg = c.model().tilt_deg();
  }
  s.estimator = KindOf(c.estimator());
  if (s.estimator == EstimatorKind::kAuto) s.estimator = EstimatorKind::kOptimal;

  s.summary.method = c.solver_summary().method();
  s.summary.iterations = c.solver_summary().iterations();
  s.summary.converged = c.solver_summary().converged();
  s.summary.initial_cost = c.solver_summary().initial_cost_mm2();
  s.summary.final_cost = c.solver_summary().final_cost_mm2();
  s.summary.report = c.solver_summary().report();

  const v1::Diagnostics& d = c.diagnostics();
  std::map<std::string, int> index_of;
  for (int i = 0; i < c.residuals_size(); ++i) index_of[c.residuals(i).point()] = i;
  for (const std::string& name : d.outliers()) {
    auto it = index_of.find(name);
    if (it != index_of.end()) s.outliers.push_back(it->second);
  }
  std::sort(s.outliers.begin(), s.outliers.end());
  if (s.estimator == EstimatorKind::kRobust) {
    RobustInfo info;
    info.scale_mm = d.robust_scale_mm();
    info.threshold_mm = d.robust_threshold_mm();
    s.robust = info;  // iterations are not kept by the service (0)
  }
  s.tilt_prior = c.options().has_tilt_sigma_deg() && c.options().tilt_sigma_deg() > 0 &&
                 s.model.family.kind != FamilyKind::kFree;

  if (c.has_uncertainty()) {
    const v1::Uncertainty& u = c.uncertainty();
    s.uncertainty.available = true;
    s.uncertainty.source = u.source();
    s.uncertainty.residual_sigma_mm = u.sigma_mm();
    s.uncertainty.dof = u.degrees_of_freedom();
    for (int i = 0; i < 3 && i < u.translation_ci95_mm_size(); ++i) {
      s.uncertainty.translation_ci95_mm(i) = u.translation_ci95_mm(i);
    }
    s.uncertainty.rotation_ci95_deg = u.rotation_ci95_deg();
  }
  s.diagnostics.redundancy = d.redundancy();
  s.diagnostics.condition_number = d.condition_number();
  if (!d.weakest_direction().empty()) s.diagnostics.weakest_direction = d.weakest_direction();
  if (d.has_installation_check()) {
    InstallationCheck check;
    check.declared_tilt_deg = d.installation_check().declared_tilt_deg();
    check.estimated_tilt_deg = d.installation_check().estimated_tilt_deg();
    check.ci95_deg = d.installation_check().ci95_deg();
    check.consistent = d.installation_check().consistent();
    s.diagnostics.installation_check = check;
  }
  for (const std::string& w : d.warnings()) s.warnings.push_back(InCliTerms(w));
  return s;
}

SolveRequestInfo RequestInfoFromCalibration(const v1::Calibration& c) {
  SolveRequestInfo info;
  info.method_requested = KindOf(c.options().estimator());
  if (c.options().prior_sigma_mm() > 0) info.options.sigma_mm = c.options().prior_sigma_mm();
  if (c.options().has_tilt_sigma_deg()) info.options.tilt_sigma_deg = c.options().tilt_sigma_deg();
  return info;
}

nlohmann::json CalibrationToJson(const v1::Calibration& c) {
  nlohmann::json j = SolutionToJson(SolutionFromCalibration(c), RequestInfoFromCalibration(c));
  j["name"] = c.name();
  const std::string prefix = "cells/";
  j["cell"] =
      c.session().rfind(prefix, 0) == 0
          ? c.session().substr(prefix.size(), c.session().find('/', prefix.size()) - prefix.size())
          : std::string();
  j["version"] = c.version();
  const std::string state = StateName(c.state());
  j["state"] = state.empty() ? nlohmann::json(nullptr) : nlohmann::json(state);
  j["session"] = c.session();
  j["create_time"] = TimeJson(c.create_time());
  j["author"] = c.author();
  j["label"] = c.label();
  j["point_set"] = {
      {"points",
       std::vector<std::string>(c.point_set().points().begin(), c.point_set().points().end())},
      {"sha256", c.point_set().sha256()},
  };
  nlohmann::json residual_points = nlohmann::json::array();
  for (const auto& r : c.residuals()) residual_points.push_back(r.point());
  j["residual_points"] = residual_points;
  j["outlier_points"] = std::vector<std::string>(c.diagnostics().outliers().begin(),
                                                 c.diagnostics().outliers().end());
  if (c.has_rejection()) {
    j["rejection"] = {{"reject_time", TimeJson(c.rejection().reject_time())},
                      {"actor", c.rejection().actor()},
                      {"reason", c.rejection().reason()}};
  } else {
    j["rejection"] = nullptr;
  }
  return j;
}

nlohmann::json CellToJson(const v1::Cell& cell) {
  nlohmann::json j = ProtoJson(cell);
  j["cell"] = LastSegment(cell.name());
  return j;
}

nlohmann::json SessionToJson(const v1::Session& session) {
  nlohmann::json j = ProtoJson(session);
  j["session"] = LastSegment(session.name());
  return j;
}

nlohmann::json PointToJson(const v1::Point& point) {
  nlohmann::json j = ProtoJson(point);
  j["point"] = LastSegment(point.name());
  return j;
}

nlohmann::json EventToJson(const v1::ActivationEvent& e) {
  return {{"cell", e.cell()},
          {"calibration", e.calibration()},
          {"version", e.version()},
          {"previous_version", e.previous_version()},
          {"actor", e.actor()},
          {"reason", e.reason()},
          {"event_time", TimeJson(e.event_time())},
          {"sequence", e.sequence()}};
}

nlohmann::json CompareToJson(const v1::CompareCalibrationsResponse& r) {
  return {{"from", r.name_a()},
          {"to", r.name_b()},
          {"delta_translation_mm", Vector3Json(ToEigen(r.delta_translation_mm()))},
          {"translation_distance_mm", FiniteOrNull(r.translation_distance_mm())},
          {"e_tran_mm", FiniteOrNull(r.e_tran_mm())},
          {"delta_rotation_deg", FiniteOrNull(r.delta_rotation_deg())},
          {"e_rot_deg", FiniteOrNull(r.e_rot_deg())},
          {"workspace_radius_mm", FiniteOrNull(r.workspace_radius_mm())},
          {"max_displacement_mm", FiniteOrNull(r.max_displacement_mm())},
          {"max_displacement_point_mm", Vector3Json(ToEigen(r.max_displacement_point_mm()))}};
}

std::string FormatTable(const std::vector<std::string>& headers,
                        const std::vector<std::vector<std::string>>& rows,
                        const std::vector<bool>& right_align) {
  std::vector<size_t> width(headers.size());
  for (size_t c = 0; c < headers.size(); ++c) width[c] = headers[c].size();
  for (const auto& row : rows) {
    for (size_t c = 0; c < row.size() && c < width.size(); ++c) {
      width[c] = std::max(width[c], row[c].size());
    }
  }
  auto line = [&](const std::vector<std::string>& cells) {
    std::string out;
    for (size_t c = 0; c < headers.size(); ++c) {
      const std::string cell = c < cells.size() ? cells[c] : std::string();
      const std::string pad(width[c] - std::min(width[c], cell.size()), ' ');
      const bool right = c < right_align.size() && right_align[c];
      if (c > 0) out += "  ";
      out += right ? pad + cell : (c + 1 == headers.size() ? cell : cell + pad);
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    return out + "\n";
  };
  std::string out = line(headers);
  for (const auto& row : rows) out += line(row);
  return out;
}

std::string FormatCalibrationTable(const v1::Calibration& c) {
  std::vector<std::vector<std::string>> rows;
  if (!c.name().empty()) rows.push_back({"calibration", c.name()});
  if (c.version() > 0) rows.push_back({"version", std::to_string(c.version())});
  rows.push_back({"state", c.version() > 0 ? StateName(c.state()) : "not stored (validate-only)"});
  rows.push_back({"session", c.session()});
  rows.push_back({"created", LocalTime(c.create_time())});
  if (!c.author().empty()) rows.push_back({"author", c.author()});
  if (!c.label().empty()) rows.push_back({"label", c.label()});
  if (c.has_rejection()) {
    rows.push_back({"rejected", LocalTime(c.rejection().reject_time()) + " by " +
                                    c.rejection().actor() + ": " + c.rejection().reason()});
  }
  std::string out;
  for (const auto& row : rows) {
    out += row[0] + std::string(24 - std::min<size_t>(24, row[0].size()), ' ') + row[1] + "\n";
  }
  const SolveRequestInfo request = RequestInfoFromCalibration(c);
  out += "\n" + FormatSolutionTable(SolutionFromCalibration(c), nullptr, &request);
  return out;
}

std::string Dump(const nlohmann::json& j) {
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace handclasp::cli
