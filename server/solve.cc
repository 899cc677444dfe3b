#include "server/solve.h"

#include <Eigen/Core>
#include <array>
#include <charconv>
#include <nlohmann/json.hpp>
#include <optional>
#include <system_error>
#include <utility>

#include "core/resource_names.h"
#include "core/rotation.h"
#include "server/convert.h"
#include "server/sha256.h"
#include "server/status_map.h"
#include "server/validate.h"

namespace handclasp::server {
namespace {

v1::Estimator Normalized(v1::Estimator e) {
  return e == v1::ESTIMATOR_UNSPECIFIED ? kDefaultEstimator : e;
}

// p1 - (R p2 + t) of every solved point, by name.
google::protobuf::RepeatedPtrField<v1::PointResidual> Residuals(
    const std::vector<std::string>& names, const PointPairs& pairs, const Solution& sol) {
  google::protobuf::RepeatedPtrField<v1::PointResidual> residuals;
  for (size_t i = 0; i < pairs.size(); ++i) {
    const Eigen::Vector3d r = pairs[i].b1_p_mm - (sol.b1_R_b2 * pairs[i].b2_p_mm + sol.b1_t_b2_mm);
    v1::PointResidual* pr = residuals.Add();
    pr->set_point(names[i]);
    pr->mutable_residual_mm()->set_x(r.x());
    pr->mutable_residual_mm()->set_y(r.y());
    pr->mutable_residual_mm()->set_z(r.z());
    pr->set_norm_mm(r.norm());
  }
  return residuals;
}

// db::Calibration::solver_summary: the solver's summary and the fit's sizes.
std::string SolverSummaryJson(const Solution& sol) {
  const v1::SolverSummary summary = ToProto(sol.summary);
  nlohmann::json summary_json = {
      {"solver", nlohmann::json::parse(
                     MessageToJsonOrEmpty(summary).empty() ? "{}" : MessageToJsonOrEmpty(summary))},
      {"rss_mm2", sol.rss_mm2},
      {"rms_mm", sol.rms_mm},
      {"max_residual_mm", sol.max_residual_mm},
      {"free_parameters", sol.free_parameters},
      {"points_used", sol.points_used}};
  return summary_json.dump();
}

}  // namespace

std::string PointSetContent(const std::vector<std::string>& names, const PointPairs& pairs) {
  // to_chars with precision 17 in general format writes what printf's
  // "%.17g" writes (the format the stored hashes were made with), several
  // times faster: 600,000 snprintf calls were 0.4 s of a 100,000-point solve.
  std::string content;
  content.reserve(names.size() * (6 * 25 + 32));
  char buf[64];
  for (size_t i = 0; i < names.size(); ++i) {
    content += names[i];
    content += '\n';
    const double values[6] = {pairs[i].b1_p_mm.x(), pairs[i].b1_p_mm.y(), pairs[i].b1_p_mm.z(),
                              pairs[i].b2_p_mm.x(), pairs[i].b2_p_mm.y(), pairs[i].b2_p_mm.z()};
    for (double v : values) {
      const auto [end, ec] =
          std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::general, 17);
      content.append(buf, ec == std::errc() ? end : buf);
      content += '\n';
    }
  }
  return content;
}

grpc::Status SessionModel(const db::Session& session, const v1::SolveOptions& options, Model* out) {
  std::optional<double> tilt_override;
  if (options.has_tilt_deg_override()) {
    tilt_override = options.tilt_deg_override();
  }
  auto model = ParseModel(session.mount1 + ":" + session.mount2, tilt_override);
  if (!model.ok()) {
    if (tilt_override) {
      return InvalidArgumentError("options.tilt_deg_override: " + model.status().message());
    }
    return FailedPreconditionError("the session's mounts '" + session.mount1 + "' and '" +
                                   session.mount2 +
                                   "' do not form a model: " + model.status().message());
  }
  *out = *model;
  return grpc::Status::OK;
}

namespace {

// The flange pose stored with a point (Point.robotk_pose), if any.
std::optional<Pose> StoredPose(const std::string& raw_pose_json) {
  if (raw_pose_json.empty()) return std::nullopt;
  v1::Pose proto;
  JsonToMessage(raw_pose_json, &proto);
  if (!proto.has_position_mm() || !proto.has_orientation_wxyz()) return std::nullopt;
  const auto& q = proto.orientation_wxyz();
  Pose pose;
  pose.position_mm =
      Eigen::Vector3d(proto.position_mm().x(), proto.position_mm().y(), proto.position_mm().z());
  pose.rotation = MatrixFromQuaternionWxyz(Eigen::Vector4d(q.w(), q.x(), q.y(), q.z()));
  return pose;
}

}  // namespace

grpc::Status MakeSolveInput(const std::string& cell_id, int64_t session_id,
                            const std::vector<db::Point>& points, const Model& model,
                            const v1::SolveOptions& options, EstimatorKind kind, SolveInput* out) {
  PointPairs pairs;
  std::vector<int64_t> ids;
  std::vector<std::string> names;
  std::array<std::vector<std::optional<Pose>>, 2> flange;
  for (const db::Point& p : points) {
    if (p.excluded) continue;
    PointPair pair;
    pair.b1_p_mm = Eigen::Vector3d(p.p1_mm[0], p.p1_mm[1], p.p1_mm[2]);
    pair.b2_p_mm = Eigen::Vector3d(p.p2_mm[0], p.p2_mm[1], p.p2_mm[2]);
    pairs.push_back(pair);
    ids.push_back(p.id);
    names.push_back(PointName(cell_id, session_id, p.id));
    flange[0].push_back(StoredPose(p.raw_pose1_json));
    flange[1].push_back(StoredPose(p.raw_pose2_json));
  }
  Problem problem{pairs, model, {}};
  if (options.prior_sigma_mm() > 0) problem.options.sigma_mm = options.prior_sigma_mm();
  if (options.has_tilt_sigma_deg()) problem.options.tilt_sigma_deg = options.tilt_sigma_deg();
  *out = SolveInput{std::move(problem), std::nullopt, kind, std::move(ids), std::move(names)};
  const std::array<bool, 2> estimate = {options.robot1_tool().estimate(),
                                        options.robot2_tool().estimate()};
  if (!estimate[0] && !estimate[1]) return grpc::Status::OK;
  auto tools = ToolProblemFromTips(out->problem.points, flange, estimate);
  if (!tools.ok()) {
    // row() names the point, field() what it lacks: robotK_pose, or toolK.
    const Status& s = tools.status();
    const std::string k = s.field().find('1') != std::string::npos ? "1" : "2";
    const std::string& name = out->point_names[s.row()];
    if (s.field().rfind("robot", 0) == 0) {
      return FailedPreconditionError(
          "options.robot" + k + "_tool.estimate needs robot " + k +
          "'s flange pose on every solved point, and " + name + " has no robot" + k +
          "_pose: push the points with their poses (handclasp point add --pose" + k +
          ") or exclude it");
    }
    return FailedPreconditionError("options.robot" + k +
                                   "_tool.estimate needs one nominal tool offset, but " + name +
                                   "'s tip was computed with another robot " + k +
                                   " offset than the first point's: solve the points of one "
                                   "tool at a time");
  }
  out->tool_problem = std::move(*tools);
  out->tool_problem->model = model;
  out->tool_problem->options = out->problem.options;
  for (int k = 0; k < 2; ++k) {
    const v1::ToolEstimation& tool = k == 0 ? options.robot1_tool() : options.robot2_tool();
    if (tool.prior_sigma_mm() > 0) {
      out->tool_problem->tools[k].prior_sigma_mm = tool.prior_sigma_mm();
    }
  }
  return grpc::Status::OK;
}

PointPairs SolvedTips(const SolveInput& input, const Solution& solution) {
  if (!input.tool_problem) return input.problem.points;
  Eigen::Vector3d offset_mm[2] = {input.tool_problem->tools[0].nominal_mm,
                                  input.tool_problem->tools[1].nominal_mm};
  for (const ToolEstimate& t : solution.tools) offset_mm[t.robot - 1] = t.offset_mm;
  return TipPoints(input.tool_problem->poses, offset_mm[0], offset_mm[1]);
}

grpc::Status SolveFailure(const StatusOr<Solution>& solution, const SolveInput& input) {
  const std::vector<std::string>& names = input.point_names;
  grpc::Status status = ToGrpcStatus(solution.status());
  const int row = solution.status().row();
  if (row >= 0 && row < static_cast<int>(names.size())) {
    status = grpc::Status(status.error_code(), status.error_message() + " (" + names[row] + ")");
  }
  if (input.problem.points.empty()) {
    status = FailedPreconditionError(
        "the session has no (non-excluded) points: add points first; " + status.error_message());
  }
  return status;
}

db::Calibration CalibrationRecord(const std::string& cell_id, int64_t session_id,
                                  const v1::SolveOptions& options, const SolveInput& input,
                                  const Solution& sol) {
  const PointPairs& pairs = input.problem.points;
  const std::vector<std::string>& names = input.point_names;
  db::Calibration record;
  record.cell_id = cell_id;
  record.session_id = session_id;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) record.b1_R_b2[3 * i + j] = sol.b1_R_b2(i, j);
    record.b1_t_b2_mm[i] = sol.b1_t_b2_mm(i);
  }
  const Eigen::Vector4d q = QuaternionWxyzFromMatrix(sol.b1_R_b2);
  for (int i = 0; i < 4; ++i) record.quaternion_wxyz[i] = q(i);
  const EulerZyz euler = EulerZyzFromMatrix(sol.b1_R_b2);
  record.euler_zyz_deg = {RadToDeg(euler.phi_rad), RadToDeg(euler.theta_rad),
                          RadToDeg(euler.psi_rad)};
  record.model = sol.model.name;
  record.estimator = std::string(EstimatorName(sol.estimator));
  v1::SolveOptions stored_options = options;
  stored_options.set_estimator(Normalized(options.estimator()));
  record.options_json = MessageToJsonOrEmpty(stored_options);
  record.point_ids = input.point_ids;
  record.point_set_sha256 = Sha256Hex(PointSetContent(names, pairs));
  record.residuals_json = ResidualsToJson(Residuals(names, SolvedTips(input, sol), sol));
  record.tool_offsets_json = ToolOffsetsToJson(sol.tools);
  if (sol.uncertainty.available) {
    record.uncertainty_json = MessageToJsonOrEmpty(ToProto(sol.uncertainty));
  }
  record.diagnostics_json = MessageToJsonOrEmpty(DiagnosticsToProto(sol, names));
  record.solver_summary = SolverSummaryJson(sol);
  return record;
}

}  // namespace handclasp::server
