#include "server/validate.h"

#include <cmath>
#include <string>
#include <utility>

#include "core/model.h"
#include "core/resource_names.h"
#include "core/tolerances.h"
#include "server/convert.h"
#include "server/status_map.h"

namespace handclasp::server {

grpc::Status CheckText(const std::string& text, const char* what, size_t max_size) {
  if (text.size() > max_size) {
    return InvalidArgumentError(std::string(what) + " is longer than " + std::to_string(max_size) +
                                " characters");
  }
  return grpc::Status::OK;
}

grpc::Status CheckVector(const v1::Vector3& v, const std::string& what, double limit_mm) {
  for (double x : {v.x(), v.y(), v.z()}) {
    if (!std::isfinite(x)) {
      return InvalidArgumentError(what + ": coordinate is not a finite number");
    }
    if (std::abs(x) > limit_mm) {
      return InvalidArgumentError(what + ": " + std::to_string(x) + " mm is beyond the limit of " +
                                  std::to_string(limit_mm) + " mm");
    }
  }
  return grpc::Status::OK;
}

// Empty mount = "unknown"; otherwise the canonical spelling of ParseMount.
grpc::Status CanonicalMount(const std::string& text, const std::string& what,
                            std::string* canonical) {
  if (text.empty()) {
    *canonical = "unknown";
    return grpc::Status::OK;
  }
  // Checked before parsing so that an error never echoes a huge input.
  if (auto s = CheckText(text, what.c_str(), kMaxMount); !s.ok()) return s;
  auto mount = handclasp::ParseMount(text);
  if (!mount.ok()) {
    return InvalidArgumentError(what + ": " + mount.status().message());
  }
  *canonical = MountName(*mount);
  return grpc::Status::OK;
}

grpc::Status CheckPageSize(int32_t page_size) {
  if (page_size < 0) return InvalidArgumentError("page_size must be >= 0");
  return grpc::Status::OK;
}

grpc::Status CheckRequestId(const std::string& request_id) {
  return CheckText(request_id, "request_id", db::kMaxRequestIdLength);
}

grpc::Status CheckRobot(const v1::Robot& robot, const std::string& what, db::Robot* out) {
  if (auto s = CheckText(robot.display_name(), (what + ".display_name").c_str(), kMaxShortText);
      !s.ok()) {
    return s;
  }
  if (auto s = CheckText(robot.model(), (what + ".model").c_str(), kMaxShortText); !s.ok()) {
    return s;
  }
  if (auto s = CanonicalMount(robot.mount(), what + ".mount", &out->mount); !s.ok()) {
    return s;
  }
  if (auto s = CheckVector(robot.tool_offset_mm(), what + ".tool_offset_mm", kMaxToolOffset_mm);
      !s.ok()) {
    return s;
  }
  out->name = robot.display_name();
  out->model = robot.model();
  out->tool_offset_mm = FromVector3(robot.tool_offset_mm());
  return grpc::Status::OK;
}

grpc::Status CheckPose(const v1::Pose& pose, const std::string& what, std::string* json) {
  if (auto s = CheckVector(pose.position_mm(), what + ".position_mm", tol::kMaxAbsCoordinate_mm);
      !s.ok()) {
    return s;
  }
  const auto& q = pose.orientation_wxyz();
  const double norm2 = q.w() * q.w() + q.x() * q.x() + q.y() * q.y() + q.z() * q.z();
  if (!std::isfinite(norm2) || (pose.has_orientation_wxyz() && norm2 == 0.0)) {
    return InvalidArgumentError(what + ".orientation_wxyz must be a finite, non-zero quaternion");
  }
  *json = MessageToJsonOrEmpty(pose);
  if (json->empty()) *json = "{}";
  return grpc::Status::OK;
}

grpc::Status CheckCreateCell(const v1::CreateCellRequest& request, db::Cell* out) {
  if (!IsValidCellId(request.cell_id())) {
    return InvalidArgumentError("bad cell_id '" + request.cell_id().substr(0, 100) +
                                "': use 1-63 characters [a-z0-9-], starting with a letter and not "
                                "ending with '-'");
  }
  const v1::Cell& in = request.cell();
  db::Cell cell;
  cell.id = request.cell_id();
  if (auto s = CheckText(in.display_name(), "cell.display_name", kMaxShortText); !s.ok()) {
    return s;
  }
  if (auto s = CheckText(in.description(), "cell.description", kMaxDescription); !s.ok()) {
    return s;
  }
  if (auto s = CheckRobot(in.robot1(), "cell.robot1", &cell.robot1); !s.ok()) {
    return s;
  }
  if (auto s = CheckRobot(in.robot2(), "cell.robot2", &cell.robot2); !s.ok()) {
    return s;
  }
  cell.display_name = in.display_name();
  cell.description = in.description();
  *out = std::move(cell);
  return grpc::Status::OK;
}

grpc::Status CheckNewSession(const v1::Session& in, db::Session* session) {
  if (!in.robot1_mount().empty()) {
    if (auto s = CanonicalMount(in.robot1_mount(), "session.robot1_mount", &session->mount1);
        !s.ok()) {
      return s;
    }
  }
  if (!in.robot2_mount().empty()) {
    if (auto s = CanonicalMount(in.robot2_mount(), "session.robot2_mount", &session->mount2);
        !s.ok()) {
      return s;
    }
  }
  if (auto s = CheckVector(in.robot1_tool_offset_mm(), "session.robot1_tool_offset_mm",
                           kMaxToolOffset_mm);
      !s.ok()) {
    return s;
  }
  if (auto s = CheckVector(in.robot2_tool_offset_mm(), "session.robot2_tool_offset_mm",
                           kMaxToolOffset_mm);
      !s.ok()) {
    return s;
  }
  if (auto s = CheckText(in.description(), "session.description", kMaxDescription); !s.ok()) {
    return s;
  }
  session->tool_offset1_mm = FromVector3(in.robot1_tool_offset_mm());
  session->tool_offset2_mm = FromVector3(in.robot2_tool_offset_mm());
  session->description = in.description();
  return grpc::Status::OK;
}

grpc::Status CheckAddPoints(const v1::AddPointsRequest& request, std::vector<db::NewPoint>* out) {
  const int n = request.points_size();
  if (n == 0) return InvalidArgumentError("points is empty: send 1 or more");
  if (n > db::kMaxPointsPerBatch) {
    return InvalidArgumentError("too many points in one batch: " + std::to_string(n) + " > " +
                                std::to_string(db::kMaxPointsPerBatch) + "; split the batch");
  }
  if (auto s = CheckRequestId(request.request_id()); !s.ok()) return s;
  if (auto s = CheckText(request.source(), "source", kMaxShortText); !s.ok()) {
    return s;
  }
  std::vector<db::NewPoint> points(n);
  for (int i = 0; i < n; ++i) {
    const v1::Point& p = request.points(i);
    const std::string where = "points[" + std::to_string(i) + "]";
    if (!p.has_b1_p_mm() || !p.has_b2_p_mm()) {
      return InvalidArgumentError(where + ": b1_p_mm and b2_p_mm are required");
    }
    if (auto s = CheckVector(p.b1_p_mm(), where + ".b1_p_mm", tol::kMaxAbsCoordinate_mm); !s.ok()) {
      return s;
    }
    if (auto s = CheckVector(p.b2_p_mm(), where + ".b2_p_mm", tol::kMaxAbsCoordinate_mm); !s.ok()) {
      return s;
    }
    points[i].p1_mm = FromVector3(p.b1_p_mm());
    points[i].p2_mm = FromVector3(p.b2_p_mm());
    if (p.has_robot1_pose()) {
      if (auto s = CheckPose(p.robot1_pose(), where + ".robot1_pose", &points[i].raw_pose1_json);
          !s.ok()) {
        return s;
      }
    }
    if (p.has_robot2_pose()) {
      if (auto s = CheckPose(p.robot2_pose(), where + ".robot2_pose", &points[i].raw_pose2_json);
          !s.ok()) {
        return s;
      }
    }
  }
  *out = std::move(points);
  return grpc::Status::OK;
}

grpc::Status CheckSolveSession(const v1::SolveSessionRequest& request, EstimatorKind* out) {
  const v1::SolveOptions& options = request.options();
  EstimatorKind kind = EstimatorKind::kAuto;
  const v1::Estimator estimator =
      options.estimator() == v1::ESTIMATOR_UNSPECIFIED ? kDefaultEstimator : options.estimator();
  switch (estimator) {
    case v1::OPTIMAL:
      kind = EstimatorKind::kOptimal;
      break;
    case v1::PAPER:
      kind = EstimatorKind::kPaper;
      break;
    case v1::ROBUST:
      kind = EstimatorKind::kRobust;
      break;
    case v1::AUTO:
      kind = EstimatorKind::kAuto;
      break;
    default:
      return InvalidArgumentError("unknown estimator " + std::to_string(options.estimator()));
  }
  const double prior_mm = options.prior_sigma_mm();
  if (!(prior_mm == 0 || (std::isfinite(prior_mm) && prior_mm >= tol::kMinSigma_mm &&
                          prior_mm <= tol::kMaxSigma_mm))) {
    return InvalidArgumentError(
        "options.prior_sigma_mm must be 0 (estimate the scale from the residuals) or a "
        "number of millimetres from 1e-6 to 1000");
  }
  if (options.has_tilt_sigma_deg()) {
    const double s_deg = options.tilt_sigma_deg();
    if (!(std::isfinite(s_deg) && s_deg >= tol::kMinTiltSigma_deg &&
          s_deg <= tol::kMaxTiltSigma_deg)) {
      return InvalidArgumentError(
          "options.tilt_sigma_deg must be a number of degrees from 1e-6 to 90 (a tilt known "
          "better than that is the installation's exact constraint: leave the prior out)");
    }
    if (kind == EstimatorKind::kPaper) {
      return InvalidArgumentError(
          "options.tilt_sigma_deg works with the OPTIMAL, ROBUST and AUTO estimators, not "
          "PAPER (the paper's constraint is exact)");
    }
  }
  for (int k = 0; k < 2; ++k) {
    const v1::ToolEstimation& tool = k == 0 ? options.robot1_tool() : options.robot2_tool();
    const std::string field = "options.robot" + std::to_string(k + 1) + "_tool";
    const double sigma_mm = tool.prior_sigma_mm();
    if (!(sigma_mm == 0 || (std::isfinite(sigma_mm) && sigma_mm >= tol::kMinToolSigma_mm &&
                            sigma_mm <= tol::kMaxSigma_mm))) {
      return InvalidArgumentError(field +
                                  ".prior_sigma_mm must be 0 (no prior) or a number of "
                                  "millimetres from 0.001 to 1000");
    }
    if (sigma_mm != 0 && !tool.estimate()) {
      return InvalidArgumentError(field +
                                  ".prior_sigma_mm is the prior of an estimated offset: "
                                  "set " +
                                  field + ".estimate too");
    }
    if (!tool.estimate()) continue;
    if (kind == EstimatorKind::kPaper) {
      return InvalidArgumentError(field +
                                  ".estimate works with the OPTIMAL, ROBUST and AUTO "
                                  "estimators, not PAPER (the paper's model has no tool offsets)");
    }
    if (options.has_tilt_sigma_deg()) {
      return InvalidArgumentError(field +
                                  ".estimate and options.tilt_sigma_deg cannot be "
                                  "combined: leave out the tilt prior (the tilt is then exact)");
    }
  }
  if (auto s = CheckText(request.label(), "label", kMaxShortText); !s.ok()) {
    return s;
  }
  if (auto s = CheckRequestId(request.request_id()); !s.ok()) return s;
  *out = kind;
  return grpc::Status::OK;
}

grpc::Status CheckCalibrationFilter(const v1::ListCalibrationsRequest& request,
                                    db::CalibrationFilter* out) {
  db::CalibrationFilter filter;
  if (request.has_since_time()) {
    int64_t us = 0;
    if (auto err = FromTimestamp(request.since_time(), &us); !err.empty()) {
      return InvalidArgumentError("since_time: " + err);
    }
    filter.since_us = us;
  }
  if (request.has_until_time()) {
    int64_t us = 0;
    if (auto err = FromTimestamp(request.until_time(), &us); !err.empty()) {
      return InvalidArgumentError("until_time: " + err);
    }
    filter.until_us = us;
  }
  if (request.state() != v1::CALIBRATION_STATE_UNSPECIFIED) {
    filter.state = FromProtoState(request.state());
    if (!filter.state) return InvalidArgumentError("unknown state filter");
  }
  switch (request.view()) {
    case v1::CALIBRATION_VIEW_UNSPECIFIED:
    case v1::BASIC:
      filter.view = db::CalibrationView::kBasic;
      break;
    case v1::FULL:
      filter.view = db::CalibrationView::kFull;
      break;
    default:
      return InvalidArgumentError("unknown view");
  }
  *out = filter;
  return grpc::Status::OK;
}

grpc::Status CheckWorkspaceRadius(double radius_mm, double* out) {
  double radius = radius_mm;
  if (!std::isfinite(radius) || radius < 0 || radius > kMaxWorkspaceRadius_mm) {
    return InvalidArgumentError("workspace_radius_mm must be a finite number in 0..1e6 mm");
  }
  if (radius == 0) radius = kDefaultWorkspaceRadius_mm;
  *out = radius;
  return grpc::Status::OK;
}

}  // namespace handclasp::server
