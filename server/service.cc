#include "server/service.h"

#include <spdlog/spdlog.h>

#include <Eigen/Core>
#include <cmath>
#include <exception>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/estimator.h"
#include "core/metrics.h"
#include "core/model.h"
#include "core/rotation.h"
#include "core/tolerances.h"
#include "server/auth.h"
#include "server/compare.h"
#include "server/convert.h"
#include "core/resource_names.h"
#include "server/sha256.h"
#include "server/status_map.h"

namespace handclasp::server {
namespace {

using grpc::ServerContext;
using grpc::StatusCode;

constexpr size_t kMaxShortText = 256;
constexpr size_t kMaxReason = 1024;
constexpr size_t kMaxDescription = 4096;
constexpr size_t kMaxRequestId = 128;
constexpr double kMaxToolOffset_mm = 10'000.0;
constexpr double kDefaultWorkspaceRadius_mm = 2000.0;
constexpr double kMaxWorkspaceRadius_mm = 1e6;
constexpr double kMaxPriorSigma_mm = 1000.0;  // as core::ValidateOptions
constexpr double kMaxTiltSigma_deg = 90.0;    // as core::ValidateOptions
constexpr size_t kMaxMount = 64;              // "tilted:<deg>" is far shorter
constexpr const char* kActorKey = "x-handclasp-actor";

const char* CodeName(StatusCode code) {
  switch (code) {
    case StatusCode::OK:
      return "OK";
    case StatusCode::CANCELLED:
      return "CANCELLED";
    case StatusCode::UNKNOWN:
      return "UNKNOWN";
    case StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    case StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case StatusCode::ABORTED:
      return "ABORTED";
    case StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case StatusCode::INTERNAL:
      return "INTERNAL";
    case StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    default:
      return "?";
  }
}

// Runs one handler: exceptions become INTERNAL, and one log line is written
// with the method, the cell, the status code and the duration.
// The authenticated caller of the request this thread is running (set by
// Run for the duration of the handler; handlers are synchronous), or null
// when the server runs without tokens.
thread_local const Principal* t_principal = nullptr;

struct PrincipalScope {
  explicit PrincipalScope(const Principal* p) { t_principal = p; }
  ~PrincipalScope() { t_principal = nullptr; }
  PrincipalScope(const PrincipalScope&) = delete;
  PrincipalScope& operator=(const PrincipalScope&) = delete;
};

// The resource names of a request whose cells the caller must be allowed on.
using Resources = std::vector<std::string_view>;
Resources ResourcesOf(const v1::CreateCellRequest& r) { return {r.cell_id()}; }
Resources ResourcesOf(const v1::GetCellRequest& r) { return {r.name()}; }
Resources ResourcesOf(const v1::ListCellsRequest&) { return {}; }
Resources ResourcesOf(const v1::CreateSessionRequest& r) { return {r.parent()}; }
Resources ResourcesOf(const v1::GetSessionRequest& r) { return {r.name()}; }
Resources ResourcesOf(const v1::ListSessionsRequest& r) { return {r.parent()}; }
Resources ResourcesOf(const v1::CloseSessionRequest& r) { return {r.name()}; }
Resources ResourcesOf(const v1::AddPointsRequest& r) { return {r.parent()}; }
Resources ResourcesOf(const v1::ListPointsRequest& r) { return {r.parent()}; }
Resources ResourcesOf(const v1::ExcludePointRequest& r) { return {r.name()}; }
Resources ResourcesOf(const v1::SolveSessionRequest& r) { return {r.name()}; }
Resources ResourcesOf(const v1::ListCalibrationsRequest& r) { return {r.parent()}; }
Resources ResourcesOf(const v1::GetCalibrationRequest& r) { return {r.name()}; }
Resources ResourcesOf(const v1::ActivateCalibrationRequest& r) { return {r.name()}; }
Resources ResourcesOf(const v1::RejectCalibrationRequest& r) { return {r.name()}; }
Resources ResourcesOf(const v1::CompareCalibrationsRequest& r) { return {r.name_a(), r.name_b()}; }
Resources ResourcesOf(const v1::WatchCalibrationsRequest& r) { return {r.parent()}; }
Resources ResourcesOf(const v1::ListAuditEventsRequest& r) { return {r.parent()}; }

// With tokens: authenticates the call and checks that its role may call
// `method` on the cells its request names, before the handler runs.
grpc::Status Admit(const char* method, const ServerContext& context, const TokenStore* tokens,
                   const Resources& resources, const Principal** principal) {
  *principal = nullptr;
  if (tokens == nullptr) return grpc::Status::OK;
  if (auto s = Authenticate(*tokens, context, principal); !s.ok()) return s;
  std::vector<std::string> cells;
  for (std::string_view r : resources) cells.push_back(CellOfResource(r));
  return Authorize(**principal, method, cells);
}

}  // namespace

template <typename Request, typename Body>
grpc::Status HandclaspServiceImpl::Run(const char* method, ServerContext* context,
                                       const Request* request, Body&& body) {
  const auto start = std::chrono::steady_clock::now();
  std::string cell;
  grpc::Status status;
  const Principal* principal = nullptr;
  try {
    const Resources resources = ResourcesOf(*request);
    status = Admit(method, *context, options_.tokens, resources, &principal);
    if (status.ok()) {
      PrincipalScope scope(principal);
      status = body(cell);
    } else if (!resources.empty()) {
      cell = CellOfResource(resources.front());
    }
  } catch (const std::exception& e) {
    status = grpc::Status(StatusCode::INTERNAL, std::string("internal error: ") + e.what());
  } catch (...) {
    status = grpc::Status(StatusCode::INTERNAL, "internal error");
  }
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  const StatusCode code = status.error_code();
  // The token's name only (never the token): "-" without tokens or before
  // authentication.
  const std::string who = principal != nullptr ? principal->name : "-";
  const bool server_fault =
      code == StatusCode::INTERNAL || code == StatusCode::DATA_LOSS || code == StatusCode::UNKNOWN;
  const auto level = server_fault                      ? spdlog::level::err
                     : status.ok()                     ? spdlog::level::info
                     : code == StatusCode::UNAVAILABLE ? spdlog::level::warn
                                                       : spdlog::level::info;
  if (status.ok()) {
    spdlog::log(level, "{} cell={} code=OK duration_ms={:.2f} peer={} token={}", method,
                cell.empty() ? "-" : cell, ms, context->peer(), who);
  } else {
    spdlog::log(level, "{} cell={} code={} duration_ms={:.2f} peer={} token={} msg=\"{}\"", method,
                cell.empty() ? "-" : cell, CodeName(code), ms, context->peer(), who,
                status.error_message());
  }
  return status;
}

namespace {

// Who is calling: the authenticated token's name when the server has
// tokens; otherwise the unauthenticated "x-handclasp-actor" metadata.
std::string Actor(const ServerContext* context) {
  if (t_principal != nullptr) return t_principal->name;
  const auto& md = context->client_metadata();
  const auto it = md.find(kActorKey);
  if (it == md.end()) return {};
  std::string actor(it->second.data(), it->second.size());
  if (actor.size() > kMaxShortText) actor.resize(kMaxShortText);
  return actor;
}

grpc::Status Cancelled() {
  return grpc::Status(StatusCode::CANCELLED,
                      "the call was cancelled or its deadline passed; nothing "
                      "was written");
}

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

v1::Estimator Normalized(v1::Estimator e) {
  return e == v1::ESTIMATOR_UNSPECIFIED ? v1::OPTIMAL : e;
}

Eigen::Matrix3d RotationOf(const db::Calibration& c) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r(i, j) = c.b1_R_b2[3 * i + j];
  }
  return r;
}

Eigen::Vector3d TranslationOf(const db::Calibration& c) {
  return Eigen::Vector3d(c.b1_t_b2_mm[0], c.b1_t_b2_mm[1], c.b1_t_b2_mm[2]);
}

// The content hashed into PointSet.sha256 (see handclasp.proto).
std::string PointSetContent(const std::vector<std::string>& names, const PointPairs& pairs) {
  std::string content;
  char buf[64];
  for (size_t i = 0; i < names.size(); ++i) {
    content += names[i];
    content += '\n';
    const double values[6] = {pairs[i].b1_p_mm.x(), pairs[i].b1_p_mm.y(), pairs[i].b1_p_mm.z(),
                              pairs[i].b2_p_mm.x(), pairs[i].b2_p_mm.y(), pairs[i].b2_p_mm.z()};
    for (double v : values) {
      std::snprintf(buf, sizeof(buf), "%.17g\n", v);
      content += buf;
    }
  }
  return content;
}

}  // namespace

HandclaspServiceImpl::HandclaspServiceImpl(db::Store* store, ServiceOptions options)
    : store_(store), options_(options) {}

void HandclaspServiceImpl::BeginShutdown() {
  shutting_down_.store(true);
  NotifyWatchers();
}

void HandclaspServiceImpl::NotifyWatchers() {
  {
    std::lock_guard<std::mutex> lock(watch_mutex_);
    ++activation_generation_;
  }
  watch_cv_.notify_all();
}

// --- cells ------------------------------------------------------------------

grpc::Status HandclaspServiceImpl::CreateCell(ServerContext* context,
                                              const v1::CreateCellRequest* request,
                                              v1::Cell* response) {
  return Run("CreateCell", context, request, [&](std::string& cell_id) {
    cell_id = request->cell_id();
    if (!IsValidCellId(request->cell_id())) {
      return InvalidArgumentError(
          "bad cell_id '" + request->cell_id().substr(0, 100) +
          "': use 1-63 characters [a-z0-9-], starting with a letter and not "
          "ending with '-'");
    }
    const v1::Cell& in = request->cell();
    db::Cell cell;
    cell.id = request->cell_id();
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
    cell.created_by = Actor(context);
    if (context->IsCancelled()) return Cancelled();
    auto created = store_->CreateCell(cell, context->peer());
    if (!created.ok()) return ToGrpcStatus(created.status());
    *response = ToProto(*created);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::GetCell(ServerContext* context,
                                           const v1::GetCellRequest* request, v1::Cell* response) {
  return Run("GetCell", context, request, [&](std::string& cell_id) {
    if (auto err = ParseCellName(request->name(), &cell_id); !err.empty()) {
      return InvalidArgumentError("name: " + err);
    }
    auto cell = store_->GetCell(cell_id);
    if (!cell.ok()) return ToGrpcStatus(cell.status());
    *response = ToProto(*cell);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::ListCells(ServerContext* context,
                                             const v1::ListCellsRequest* request,
                                             v1::ListCellsResponse* response) {
  return Run("ListCells", context, request, [&](std::string&) {
    if (auto s = CheckPageSize(request->page_size()); !s.ok()) return s;
    auto page = store_->ListCells(request->page_size(), request->page_token());
    if (!page.ok()) return ToGrpcStatus(page.status());
    for (const auto& cell : page->items) *response->add_cells() = ToProto(cell);
    response->set_next_page_token(page->next_page_token);
    return grpc::Status::OK;
  });
}

// --- sessions ---------------------------------------------------------------

grpc::Status HandclaspServiceImpl::CreateSession(ServerContext* context,
                                                 const v1::CreateSessionRequest* request,
                                                 v1::Session* response) {
  return Run("CreateSession", context, request, [&](std::string& cell_id) {
    if (auto err = ParseCellName(request->parent(), &cell_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    const v1::Session& in = request->session();
    db::Session session;
    session.cell_id = cell_id;
    if (!in.robot1_mount().empty()) {
      if (auto s = CanonicalMount(in.robot1_mount(), "session.robot1_mount", &session.mount1);
          !s.ok()) {
        return s;
      }
    }
    if (!in.robot2_mount().empty()) {
      if (auto s = CanonicalMount(in.robot2_mount(), "session.robot2_mount", &session.mount2);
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
    session.tool_offset1_mm = FromVector3(in.robot1_tool_offset_mm());
    session.tool_offset2_mm = FromVector3(in.robot2_tool_offset_mm());
    session.description = in.description();
    session.opened_by = Actor(context);
    if (context->IsCancelled()) return Cancelled();
    auto created = store_->CreateSession(session, context->peer());
    if (!created.ok()) return ToGrpcStatus(created.status());
    *response = ToProto(*created);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::GetSession(ServerContext* context,
                                              const v1::GetSessionRequest* request,
                                              v1::Session* response) {
  return Run("GetSession", context, request, [&](std::string& cell_id) {
    int64_t session_id = 0;
    if (auto err = ParseSessionName(request->name(), &cell_id, &session_id); !err.empty()) {
      return InvalidArgumentError("name: " + err);
    }
    auto session = store_->GetSession(cell_id, session_id);
    if (!session.ok()) return ToGrpcStatus(session.status());
    *response = ToProto(*session);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::ListSessions(ServerContext* context,
                                                const v1::ListSessionsRequest* request,
                                                v1::ListSessionsResponse* response) {
  return Run("ListSessions", context, request, [&](std::string& cell_id) {
    if (auto err = ParseCellName(request->parent(), &cell_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    if (auto s = CheckPageSize(request->page_size()); !s.ok()) return s;
    auto page = store_->ListSessions(cell_id, request->page_size(), request->page_token());
    if (!page.ok()) return ToGrpcStatus(page.status());
    for (const auto& s : page->items) *response->add_sessions() = ToProto(s);
    response->set_next_page_token(page->next_page_token);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::CloseSession(ServerContext* context,
                                                const v1::CloseSessionRequest* request,
                                                v1::Session* response) {
  return Run("CloseSession", context, request, [&](std::string& cell_id) {
    int64_t session_id = 0;
    if (auto err = ParseSessionName(request->name(), &cell_id, &session_id); !err.empty()) {
      return InvalidArgumentError("name: " + err);
    }
    if (context->IsCancelled()) return Cancelled();
    auto session = store_->CloseSession(cell_id, session_id, Actor(context), context->peer());
    if (!session.ok()) return ToGrpcStatus(session.status());
    *response = ToProto(*session);
    return grpc::Status::OK;
  });
}

// --- points -----------------------------------------------------------------

grpc::Status HandclaspServiceImpl::AddPoints(ServerContext* context,
                                             const v1::AddPointsRequest* request,
                                             v1::AddPointsResponse* response) {
  return Run("AddPoints", context, request, [&](std::string& cell_id) {
    int64_t session_id = 0;
    if (auto err = ParseSessionName(request->parent(), &cell_id, &session_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    const int n = request->points_size();
    if (n == 0) return InvalidArgumentError("points is empty: send 1 or more");
    if (n > db::kMaxPointsPerBatch) {
      return InvalidArgumentError("too many points in one batch: " + std::to_string(n) + " > " +
                                  std::to_string(db::kMaxPointsPerBatch) + "; split the batch");
    }
    if (auto s = CheckText(request->request_id(), "request_id", kMaxRequestId); !s.ok()) {
      return s;
    }
    if (auto s = CheckText(request->source(), "source", kMaxShortText); !s.ok()) {
      return s;
    }
    std::vector<db::NewPoint> points(n);
    for (int i = 0; i < n; ++i) {
      const v1::Point& p = request->points(i);
      const std::string where = "points[" + std::to_string(i) + "]";
      if (!p.has_b1_p_mm() || !p.has_b2_p_mm()) {
        return InvalidArgumentError(where + ": b1_p_mm and b2_p_mm are required");
      }
      if (auto s = CheckVector(p.b1_p_mm(), where + ".b1_p_mm", tol::kMaxAbsCoordinate_mm);
          !s.ok()) {
        return s;
      }
      if (auto s = CheckVector(p.b2_p_mm(), where + ".b2_p_mm", tol::kMaxAbsCoordinate_mm);
          !s.ok()) {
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
    const std::string actor = Actor(context);
    const std::string source = request->source().empty() ? context->peer() : request->source();
    if (context->IsCancelled()) return Cancelled();
    auto added =
        store_->AddPoints(cell_id, session_id, request->request_id(), points, actor, source,
                          context->peer());
    if (!added.ok()) return ToGrpcStatus(added.status());
    if (static_cast<int>(added->point_ids.size()) != n) {
      return grpc::Status(StatusCode::INTERNAL, "store returned a wrong number of point ids");
    }
    for (int i = 0; i < n; ++i) {
      v1::Point* out = response->add_points();
      out->set_name(PointName(cell_id, session_id, added->point_ids[i]));
      *out->mutable_b1_p_mm() = request->points(i).b1_p_mm();
      *out->mutable_b2_p_mm() = request->points(i).b2_p_mm();
      if (request->points(i).has_robot1_pose()) {
        *out->mutable_robot1_pose() = request->points(i).robot1_pose();
      }
      if (request->points(i).has_robot2_pose()) {
        *out->mutable_robot2_pose() = request->points(i).robot2_pose();
      }
      out->set_source(source);
      out->set_request_id(request->request_id());
      out->set_actor(actor);
    }
    response->set_replayed(added->replayed);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::ListPoints(ServerContext* context,
                                              const v1::ListPointsRequest* request,
                                              v1::ListPointsResponse* response) {
  return Run("ListPoints", context, request, [&](std::string& cell_id) {
    int64_t session_id = 0;
    if (auto err = ParseSessionName(request->parent(), &cell_id, &session_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    if (auto s = CheckPageSize(request->page_size()); !s.ok()) return s;
    auto page =
        store_->ListPoints(cell_id, session_id, request->page_size(), request->page_token());
    if (!page.ok()) return ToGrpcStatus(page.status());
    for (const auto& p : page->items) *response->add_points() = ToProto(p);
    response->set_next_page_token(page->next_page_token);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::ExcludePoint(ServerContext* context,
                                                const v1::ExcludePointRequest* request,
                                                v1::Point* response) {
  return Run("ExcludePoint", context, request, [&](std::string& cell_id) {
    int64_t session_id = 0, point_id = 0;
    if (auto err = ParsePointName(request->name(), &cell_id, &session_id, &point_id);
        !err.empty()) {
      return InvalidArgumentError("name: " + err);
    }
    if (auto s = CheckText(request->reason(), "reason", kMaxReason); !s.ok()) {
      return s;
    }
    if (context->IsCancelled()) return Cancelled();
    auto point =
        store_->ExcludePoint(cell_id, session_id, point_id, request->reason(), Actor(context),
                             context->peer());
    if (!point.ok()) return ToGrpcStatus(point.status());
    *response = ToProto(*point);
    return grpc::Status::OK;
  });
}

// --- calibrations -------------------------------------------------------------

grpc::Status HandclaspServiceImpl::SolveSession(ServerContext* context,
                                                const v1::SolveSessionRequest* request,
                                                v1::Calibration* response) {
  return Run("SolveSession", context, request, [&](std::string& cell_id) {
    int64_t session_id = 0;
    if (auto err = ParseSessionName(request->name(), &cell_id, &session_id); !err.empty()) {
      return InvalidArgumentError("name: " + err);
    }
    const v1::SolveOptions& options = request->options();
    EstimatorKind kind = EstimatorKind::kOptimal;
    switch (options.estimator()) {
      case v1::ESTIMATOR_UNSPECIFIED:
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
    if (!std::isfinite(options.prior_sigma_mm()) || options.prior_sigma_mm() < 0 ||
        options.prior_sigma_mm() > kMaxPriorSigma_mm) {
      return InvalidArgumentError(
          "options.prior_sigma_mm must be 0 (estimate the scale from the residuals) or a "
          "positive number of millimetres up to 1000");
    }
    if (options.has_tilt_sigma_deg()) {
      const double s_deg = options.tilt_sigma_deg();
      if (!(std::isfinite(s_deg) && s_deg > 0 && s_deg <= kMaxTiltSigma_deg)) {
        return InvalidArgumentError(
            "options.tilt_sigma_deg must be a positive number of degrees up to 90");
      }
      if (kind == EstimatorKind::kPaper) {
        return InvalidArgumentError(
            "options.tilt_sigma_deg works with the OPTIMAL, ROBUST and AUTO estimators, not "
            "PAPER (the paper's constraint is exact)");
      }
    }
    if (auto s = CheckText(request->label(), "label", kMaxShortText); !s.ok()) {
      return s;
    }
    std::optional<double> tilt_override;
    if (options.has_tilt_deg_override()) {
      tilt_override = options.tilt_deg_override();
    }

    auto session = store_->GetSession(cell_id, session_id);
    if (!session.ok()) return ToGrpcStatus(session.status());
    auto model = ParseModel(session->mount1 + ":" + session->mount2, tilt_override);
    if (!model.ok()) {
      if (tilt_override) {
        return InvalidArgumentError("options.tilt_deg_override: " + model.status().message());
      }
      return FailedPreconditionError("the session's mounts '" + session->mount1 + "' and '" +
                                     session->mount2 +
                                     "' do not form a model: " + model.status().message());
    }
    auto all_points = store_->GetAllPoints(cell_id, session_id);
    if (!all_points.ok()) return ToGrpcStatus(all_points.status());
    PointPairs pairs;
    std::vector<int64_t> ids;
    std::vector<std::string> names;
    for (const db::Point& p : *all_points) {
      if (p.excluded) continue;
      PointPair pair;
      pair.b1_p_mm = Eigen::Vector3d(p.p1_mm[0], p.p1_mm[1], p.p1_mm[2]);
      pair.b2_p_mm = Eigen::Vector3d(p.p2_mm[0], p.p2_mm[1], p.p2_mm[2]);
      pairs.push_back(pair);
      ids.push_back(p.id);
      names.push_back(PointName(cell_id, session_id, p.id));
    }
    if (context->IsCancelled()) return Cancelled();

    Problem problem{pairs, *model, {}};
    if (options.prior_sigma_mm() > 0) problem.options.sigma_mm = options.prior_sigma_mm();
    if (options.has_tilt_sigma_deg()) problem.options.tilt_sigma_deg = options.tilt_sigma_deg();
    auto solution = Solve(problem, kind);
    if (!solution.ok()) {
      grpc::Status status = ToGrpcStatus(solution.status());
      const int row = solution.status().row();
      if (row >= 0 && row < static_cast<int>(names.size())) {
        status =
            grpc::Status(status.error_code(), status.error_message() + " (" + names[row] + ")");
      }
      if (pairs.empty()) {
        status =
            FailedPreconditionError("the session has no (non-excluded) points: add points first; " +
                                    status.error_message());
      }
      return status;
    }
    const Solution& sol = *solution;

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
    record.point_ids = ids;
    record.point_set_sha256 = Sha256Hex(PointSetContent(names, pairs));

    google::protobuf::RepeatedPtrField<v1::PointResidual> residuals;
    for (size_t i = 0; i < pairs.size(); ++i) {
      const Eigen::Vector3d r =
          pairs[i].b1_p_mm - (sol.b1_R_b2 * pairs[i].b2_p_mm + sol.b1_t_b2_mm);
      v1::PointResidual* pr = residuals.Add();
      pr->set_point(names[i]);
      pr->mutable_residual_mm()->set_x(r.x());
      pr->mutable_residual_mm()->set_y(r.y());
      pr->mutable_residual_mm()->set_z(r.z());
      pr->set_norm_mm(r.norm());
    }
    record.residuals_json = ResidualsToJson(residuals);
    if (sol.uncertainty.available) {
      v1::Uncertainty uncertainty;
      for (int i = 0; i < 3; ++i) {
        uncertainty.add_translation_ci95_mm(sol.uncertainty.translation_ci95_mm(i));
      }
      uncertainty.set_rotation_ci95_deg(sol.uncertainty.rotation_ci95_deg);
      uncertainty.set_sigma_mm(sol.uncertainty.residual_sigma_mm);
      uncertainty.set_degrees_of_freedom(sol.uncertainty.dof);
      uncertainty.set_source(sol.uncertainty.source);
      record.uncertainty_json = MessageToJsonOrEmpty(uncertainty);
    }
    v1::Diagnostics diagnostics;
    for (int index : sol.outliers) {
      if (index >= 0 && index < static_cast<int>(names.size())) {
        diagnostics.add_outliers(names[index]);
      }
    }
    for (const auto& w : sol.warnings) diagnostics.add_warnings(w);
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
    record.diagnostics_json = MessageToJsonOrEmpty(diagnostics);
    v1::SolverSummary summary;
    summary.set_method(sol.summary.method);
    summary.set_iterations(sol.summary.iterations);
    summary.set_converged(sol.summary.converged);
    summary.set_initial_cost_mm2(sol.summary.initial_cost);
    summary.set_final_cost_mm2(sol.summary.final_cost);
    summary.set_report(sol.summary.report);
    nlohmann::json summary_json = {
        {"solver", nlohmann::json::parse(MessageToJsonOrEmpty(summary).empty()
                                             ? "{}"
                                             : MessageToJsonOrEmpty(summary))},
        {"rss_mm2", sol.rss_mm2},
        {"rms_mm", sol.rms_mm},
        {"max_residual_mm", sol.max_residual_mm},
        {"free_parameters", sol.free_parameters},
        {"points_used", sol.points_used}};
    record.solver_summary = summary_json.dump();
    record.label = request->label();
    record.author = Actor(context);

    if (request->validate_only()) {
      *response = ToProto(record);
      response->clear_name();
      response->clear_version();
      response->clear_state();
      response->clear_create_time();
      return grpc::Status::OK;
    }
    if (context->IsCancelled()) return Cancelled();
    auto stored = store_->InsertCalibration(record, context->peer());
    if (!stored.ok()) return ToGrpcStatus(stored.status());
    *response = ToProto(*stored);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::ListCalibrations(ServerContext* context,
                                                    const v1::ListCalibrationsRequest* request,
                                                    v1::ListCalibrationsResponse* response) {
  return Run("ListCalibrations", context, request, [&](std::string& cell_id) {
    if (auto err = ParseCellName(request->parent(), &cell_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    if (auto s = CheckPageSize(request->page_size()); !s.ok()) return s;
    db::CalibrationFilter filter;
    if (request->has_since_time()) {
      int64_t us = 0;
      if (auto err = FromTimestamp(request->since_time(), &us); !err.empty()) {
        return InvalidArgumentError("since_time: " + err);
      }
      filter.since_us = us;
    }
    if (request->has_until_time()) {
      int64_t us = 0;
      if (auto err = FromTimestamp(request->until_time(), &us); !err.empty()) {
        return InvalidArgumentError("until_time: " + err);
      }
      filter.until_us = us;
    }
    if (request->state() != v1::CALIBRATION_STATE_UNSPECIFIED) {
      filter.state = FromProtoState(request->state());
      if (!filter.state) return InvalidArgumentError("unknown state filter");
    }
    switch (request->view()) {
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
    auto page =
        store_->ListCalibrations(cell_id, filter, request->page_size(), request->page_token());
    if (!page.ok()) return ToGrpcStatus(page.status());
    for (const auto& c : page->items) *response->add_calibrations() = ToProto(c);
    response->set_next_page_token(page->next_page_token);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::ResolveCalibration(const std::string& name,
                                                      const google::protobuf::Timestamp* at_time,
                                                      db::Calibration* out) {
  CalibrationRef ref;
  if (auto err = ParseCalibrationName(name, &ref); !err.empty()) {
    return InvalidArgumentError("name: " + err);
  }
  if (ref.version) {
    if (at_time != nullptr) {
      return InvalidArgumentError(
          "active_time is only allowed with cells/{cell}/calibrations/active");
    }
    auto c = store_->GetCalibration(ref.cell, *ref.version);
    if (!c.ok()) return ToGrpcStatus(c.status());
    *out = std::move(c).value();
    return grpc::Status::OK;
  }
  std::optional<int64_t> at_us;
  if (at_time != nullptr) {
    int64_t us = 0;
    if (auto err = FromTimestamp(*at_time, &us); !err.empty()) {
      return InvalidArgumentError("active_time: " + err);
    }
    at_us = us;
  }
  auto active = store_->GetActiveCalibration(ref.cell, at_us);
  if (!active.ok()) return ToGrpcStatus(active.status());
  *out = std::move(active->calibration);
  return grpc::Status::OK;
}

grpc::Status HandclaspServiceImpl::GetCalibration(ServerContext* context,
                                                  const v1::GetCalibrationRequest* request,
                                                  v1::Calibration* response) {
  return Run("GetCalibration", context, request, [&](std::string& cell_id) {
    CalibrationRef ref;
    if (ParseCalibrationName(request->name(), &ref).empty()) cell_id = ref.cell;
    db::Calibration c;
    if (auto s = ResolveCalibration(
            request->name(), request->has_active_time() ? &request->active_time() : nullptr, &c);
        !s.ok()) {
      return s;
    }
    *response = ToProto(c);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::ActivateCalibration(
    ServerContext* context, const v1::ActivateCalibrationRequest* request,
    v1::Calibration* response) {
  return Run("ActivateCalibration", context, request, [&](std::string& cell_id) {
    CalibrationRef ref;
    if (auto err = ParseCalibrationName(request->name(), &ref); !err.empty()) {
      return InvalidArgumentError("name: " + err);
    }
    cell_id = ref.cell;
    if (!ref.version) {
      return InvalidArgumentError(
          "name a version to activate (cells/{cell}/calibrations/{version}), "
          "not 'active'");
    }
    if (request->reason().empty()) {
      return InvalidArgumentError(
          "reason is required: say why this version "
          "is activated");
    }
    if (auto s = CheckText(request->reason(), "reason", kMaxReason); !s.ok()) {
      return s;
    }
    if (context->IsCancelled()) return Cancelled();
    auto event = store_->Activate(ref.cell, *ref.version, Actor(context), request->reason(),
                                  context->peer());
    if (!event.ok()) return ToGrpcStatus(event.status());
    NotifyWatchers();
    auto c = store_->GetCalibration(ref.cell, *ref.version);
    if (!c.ok()) return ToGrpcStatus(c.status());
    *response = ToProto(*c);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::RejectCalibration(ServerContext* context,
                                                     const v1::RejectCalibrationRequest* request,
                                                     v1::Calibration* response) {
  return Run("RejectCalibration", context, request, [&](std::string& cell_id) {
    CalibrationRef ref;
    if (auto err = ParseCalibrationName(request->name(), &ref); !err.empty()) {
      return InvalidArgumentError("name: " + err);
    }
    cell_id = ref.cell;
    if (!ref.version) {
      return InvalidArgumentError("name a version to reject (cells/{cell}/calibrations/{version})");
    }
    if (request->reason().empty()) {
      return InvalidArgumentError("reason is required: say why it is rejected");
    }
    if (auto s = CheckText(request->reason(), "reason", kMaxReason); !s.ok()) {
      return s;
    }
    if (context->IsCancelled()) return Cancelled();
    auto rejection = store_->Reject(ref.cell, *ref.version, Actor(context), request->reason(),
                                    context->peer());
    if (!rejection.ok()) return ToGrpcStatus(rejection.status());
    auto c = store_->GetCalibration(ref.cell, *ref.version);
    if (!c.ok()) return ToGrpcStatus(c.status());
    *response = ToProto(*c);
    return grpc::Status::OK;
  });
}

grpc::Status HandclaspServiceImpl::CompareCalibrations(
    ServerContext* context, const v1::CompareCalibrationsRequest* request,
    v1::CompareCalibrationsResponse* response) {
  return Run("CompareCalibrations", context, request, [&](std::string& cell_id) {
    CalibrationRef ref;
    if (ParseCalibrationName(request->name_a(), &ref).empty()) cell_id = ref.cell;
    double radius = request->workspace_radius_mm();
    if (!std::isfinite(radius) || radius < 0 || radius > kMaxWorkspaceRadius_mm) {
      return InvalidArgumentError("workspace_radius_mm must be a finite number in 0..1e6 mm");
    }
    if (radius == 0) radius = kDefaultWorkspaceRadius_mm;
    db::Calibration a, b;
    if (auto s = ResolveCalibration(request->name_a(), nullptr, &a); !s.ok()) {
      return grpc::Status(s.error_code(), "name_a: " + s.error_message());
    }
    if (auto s = ResolveCalibration(request->name_b(), nullptr, &b); !s.ok()) {
      return grpc::Status(s.error_code(), "name_b: " + s.error_message());
    }
    const Eigen::Matrix3d a_R = RotationOf(a), b_R = RotationOf(b);
    const Eigen::Vector3d a_t = TranslationOf(a), b_t = TranslationOf(b);
    if (!IsRotation(a_R) || !IsRotation(b_R)) {
      return FailedPreconditionError("a stored rotation is not orthonormal; cannot compare");
    }
    response->set_name_a(CalibrationName(a.cell_id, a.version));
    response->set_name_b(CalibrationName(b.cell_id, b.version));
    const Eigen::Vector3d delta = b_t - a_t;
    response->mutable_delta_translation_mm()->set_x(delta.x());
    response->mutable_delta_translation_mm()->set_y(delta.y());
    response->mutable_delta_translation_mm()->set_z(delta.z());
    response->set_translation_distance_mm(delta.norm());
    response->set_e_tran_mm(ETran_mm(a_t, b_t));
    response->set_delta_rotation_deg(RadToDeg(GeodesicAngle(a_R, b_R)));
    response->set_e_rot_deg(ERot_deg(a_R, b_R));
    response->set_workspace_radius_mm(radius);
    const MaxDisplacement md = MaxDisplacementOverBall(a_R, a_t, b_R, b_t, radius);
    response->set_max_displacement_mm(md.max_mm);
    response->mutable_max_displacement_point_mm()->set_x(md.b2_p_mm.x());
    response->mutable_max_displacement_point_mm()->set_y(md.b2_p_mm.y());
    response->mutable_max_displacement_point_mm()->set_z(md.b2_p_mm.z());
    return grpc::Status::OK;
  });
}

// --- watch --------------------------------------------------------------------

grpc::Status HandclaspServiceImpl::WatchCalibrations(
    ServerContext* context, const v1::WatchCalibrationsRequest* request,
    grpc::ServerWriter<v1::ActivationEvent>* writer) {
  return Run("WatchCalibrations", context, request, [&](std::string& cell_id) {
    if (auto err = ParseCellName(request->parent(), &cell_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    if (request->has_after_sequence() && request->after_sequence() < 0) {
      return InvalidArgumentError("after_sequence must be >= 0");
    }
    auto cell = store_->GetCell(cell_id);
    if (!cell.ok()) return ToGrpcStatus(cell.status());
    const grpc::Status shutting_down(StatusCode::UNAVAILABLE,
                                     "the server is shutting down; reconnect");
    if (shutting_down_.load()) return shutting_down;
    struct WatchSlot {
      std::atomic<int>& open;
      ~WatchSlot() { --open; }
    } slot{open_watches_};
    if (++open_watches_ > options_.max_watches) {
      return grpc::Status(StatusCode::RESOURCE_EXHAUSTED,
                          "too many watch streams are open on this server (" +
                              std::to_string(options_.max_watches) +
                              "); close one, or poll ListCalibrations instead");
    }

    int64_t last_seq = 0;
    if (request->has_after_sequence()) {
      last_seq = request->after_sequence();
    } else {
      // Skip to the current end of the log.
      while (true) {
        auto events = store_->ListActivations(cell_id, last_seq, 0);
        if (!events.ok()) return ToGrpcStatus(events.status());
        if (events->empty()) break;
        last_seq = events->back().seq;
      }
    }
    // An initial (empty) metadata flush so that the client sees the stream
    // open before the first event.
    writer->SendInitialMetadata();
    while (true) {
      if (context->IsCancelled()) return grpc::Status::OK;
      if (shutting_down_.load()) return shutting_down;
      uint64_t generation = 0;
      {
        std::lock_guard<std::mutex> lock(watch_mutex_);
        generation = activation_generation_;
      }
      auto events = store_->ListActivations(cell_id, last_seq, 0);
      if (!events.ok() && events.status().code() != handclasp::StatusCode::kUnavailable) {
        return ToGrpcStatus(events.status());
      }
      if (events.ok()) {
        for (const auto& e : *events) {
          if (!writer->Write(ToProto(e))) return grpc::Status::OK;  // gone
          last_seq = e.seq;
        }
      }
      std::unique_lock<std::mutex> lock(watch_mutex_);
      watch_cv_.wait_for(lock, options_.watch_poll_interval, [&] {
        return activation_generation_ != generation || shutting_down_.load();
      });
    }
  });
}

// --- audit --------------------------------------------------------------------

grpc::Status HandclaspServiceImpl::ListAuditEvents(ServerContext* context,
                                                   const v1::ListAuditEventsRequest* request,
                                                   v1::ListAuditEventsResponse* response) {
  return Run("ListAuditEvents", context, request, [&](std::string& cell_id) {
    if (auto err = ParseCellName(request->parent(), &cell_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    if (auto s = CheckPageSize(request->page_size()); !s.ok()) return s;
    auto page = store_->ListAuditEvents(cell_id, request->page_size(), request->page_token());
    if (!page.ok()) return ToGrpcStatus(page.status());
    for (const auto& e : page->items) *response->add_events() = ToProto(e);
    response->set_next_page_token(page->next_page_token);
    return grpc::Status::OK;
  });
}

}  // namespace handclasp::server
