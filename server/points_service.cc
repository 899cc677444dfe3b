// HandclaspServiceImpl: the points of a session (AddPoints, ListPoints,
// ExcludePoint).
#include <string>
#include <vector>

#include "core/resource_names.h"
#include "server/convert.h"
#include "server/failpoints.h"
#include "server/handler.h"
#include "server/request_identity.h"
#include "server/service.h"
#include "server/status_map.h"
#include "server/validate.h"

namespace handclasp::server {

using grpc::ServerContext;
using grpc::StatusCode;

grpc::Status HandclaspServiceImpl::AddPoints(ServerContext* context,
                                             const v1::AddPointsRequest* request,
                                             v1::AddPointsResponse* response) {
  return Run("AddPoints", context, request, [&](std::string& cell_id) {
    int64_t session_id = 0;
    if (auto err = ParseSessionName(request->parent(), &cell_id, &session_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    std::vector<db::NewPoint> points;
    if (auto s = CheckAddPoints(*request, &points); !s.ok()) return s;
    const int n = request->points_size();
    const std::string actor = Actor(context);
    const std::string source = request->source().empty() ? context->peer() : request->source();
    if (context->IsCancelled()) return Cancelled();
    auto added = store_->AddPoints(cell_id, session_id, request->request_id(), points, actor,
                                   source, context->peer());
    if (!added.ok()) return ToGrpcStatus(added.status());
    AfterAddPointsCommitted();  // TEST ONLY, server/failpoints.h
    if (static_cast<int>(added->point_ids.size()) != n) {
      return grpc::Status(StatusCode::INTERNAL, "store returned a wrong number of point ids");
    }
    *response = AddPointsResponseOf(*request, cell_id, session_id, *added, source, actor);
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
    if (auto s = CheckRequestId(request->request_id()); !s.ok()) return s;
    if (context->IsCancelled()) return Cancelled();
    auto point = store_->ExcludePoint(cell_id, session_id, point_id, request->reason(),
                                      Actor(context), context->peer(),
                                      ExcludePointKey(*request, cell_id, session_id, point_id));
    if (!point.ok()) return ToGrpcStatus(point.status());
    *response = ToProto(*point);
    return grpc::Status::OK;
  });
}

}  // namespace handclasp::server
