// HandclaspServiceImpl: the calibrations of a cell (SolveSession,
// ListCalibrations, GetCalibration, ActivateCalibration, RejectCalibration,
// CompareCalibrations).
#include <chrono>
#include <optional>
#include <string>
#include <utility>

#include "core/resource_names.h"
#include "server/compare.h"
#include "server/convert.h"
#include "server/handler.h"
#include "server/metrics.h"
#include "server/request_identity.h"
#include "server/service.h"
#include "server/solve.h"
#include "server/solve_pool.h"
#include "server/status_map.h"
#include "server/validate.h"

namespace handclasp::server {

using grpc::ServerContext;

grpc::Status HandclaspServiceImpl::SolveSession(ServerContext* context,
                                                const v1::SolveSessionRequest* request,
                                                v1::Calibration* response) {
  return Run("SolveSession", context, request, [&](std::string& cell_id) {
    int64_t session_id = 0;
    if (auto err = ParseSessionName(request->name(), &cell_id, &session_id); !err.empty()) {
      return InvalidArgumentError("name: " + err);
    }
    EstimatorKind kind = EstimatorKind::kOptimal;
    if (auto s = CheckSolveSession(*request, &kind); !s.ok()) return s;
    // Exactly once: a retry of a stored solve is answered from the request
    // log without solving again (InsertCalibration checks again, inside its
    // transaction, for a retry that raced this one).
    const db::RequestKey request_key = SolveSessionKey(*request, cell_id, session_id);
    if (!request_key.request_id.empty()) {
      auto earlier = store_->FindRequest(cell_id, db::RequestMethod::kSolveSession, request_key);
      if (!earlier.ok()) return ToGrpcStatus(earlier.status());
      if (earlier->has_value()) {
        auto first = store_->GetCalibration(cell_id, (*earlier)->result_key);
        if (!first.ok()) return ToGrpcStatus(first.status());
        *response = ToProto(*first);
        return grpc::Status::OK;
      }
    }
    auto session = store_->GetSession(cell_id, session_id);
    if (!session.ok()) return ToGrpcStatus(session.status());
    Model model;
    if (auto s = SessionModel(*session, request->options(), &model); !s.ok()) return s;
    if (auto s = RefuseIfFull(*solve_pool_, context); !s.ok()) return s;  // before the big read
    auto all_points = store_->GetAllPoints(cell_id, session_id);
    if (!all_points.ok()) return ToGrpcStatus(all_points.status());
    SolveInput input;
    if (auto s = MakeSolveInput(cell_id, session_id, *all_points, model, request->options(), kind,
                                &input);
        !s.ok()) {
      return s;
    }
    if (context->IsCancelled()) return Cancelled();

    // On the bounded solve pool (solve_pool.h): refused at once when it is
    // full; stopped (and nothing stored) once the deadline passes, the call
    // is cancelled or the server shuts down.
    const StopCheck stop = CallStopCheck(*context);
    std::optional<StatusOr<Solution>> solved;
    std::chrono::milliseconds retry_after{0};
    const Status pooled = solve_pool_->Run(
        stop,
        [&](const StopCheck& pool_stop) {
          if (input.tool_problem) {
            ToolProblem problem = *input.tool_problem;  // the copy carries the hook
            problem.stop = pool_stop;
            solved = MeteredToolSolve(problem, input.kind);
          } else {
            Problem problem = input.problem;  // the copy carries the hook
            problem.stop = pool_stop;
            solved = MeteredSolve(problem, input.kind);
          }
          return pool_stop();  // a solve that ended past its deadline counts as stopped
        },
        &retry_after);
    if (!pooled.ok()) return PoolAnswer(context, pooled, retry_after);
    const StatusOr<Solution>& solution = *solved;
    if (!solution.ok()) return SolveFailure(solution, input);
    db::Calibration record =
        CalibrationRecord(cell_id, session_id, request->options(), input, *solution);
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
    if (Status s = stop(); !s.ok()) return ToGrpcStatus(s);
    if (context->IsCancelled()) return Cancelled();
    auto stored = store_->InsertCalibration(record, context->peer(), request_key);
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
    if (auto s = CheckCalibrationFilter(*request, &filter); !s.ok()) return s;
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
    if (auto s = CheckRequestId(request->request_id()); !s.ok()) return s;
    if (context->IsCancelled()) return Cancelled();
    auto event =
        store_->Activate(ref.cell, *ref.version, Actor(context), request->reason(), context->peer(),
                         ActivateCalibrationKey(*request, ref.cell, *ref.version));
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
    if (auto s = CheckRequestId(request->request_id()); !s.ok()) return s;
    if (context->IsCancelled()) return Cancelled();
    auto rejection =
        store_->Reject(ref.cell, *ref.version, Actor(context), request->reason(), context->peer(),
                       RejectCalibrationKey(*request, ref.cell, *ref.version));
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
    double radius = 0;
    if (auto s = CheckWorkspaceRadius(request->workspace_radius_mm(), &radius); !s.ok()) return s;
    db::Calibration a, b;
    if (auto s = ResolveCalibration(request->name_a(), nullptr, &a); !s.ok()) {
      return grpc::Status(s.error_code(), "name_a: " + s.error_message());
    }
    if (auto s = ResolveCalibration(request->name_b(), nullptr, &b); !s.ok()) {
      return grpc::Status(s.error_code(), "name_b: " + s.error_message());
    }
    return CompareStored(a, b, radius, response);
  });
}

}  // namespace handclasp::server
