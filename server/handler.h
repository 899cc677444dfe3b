// What every handler file of HandclaspServiceImpl (*_service.cc) uses: the
// wrapper each request runs through (HandclaspServiceImpl::Run: tokens,
// exceptions to INTERNAL, one log line), who is calling (Actor) and the
// answer to a cancelled call.
#pragma once

#include <grpcpp/grpcpp.h>

#include <functional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "server/service.h"

namespace handclasp::server {

// The resource names of a request whose cells the caller must be allowed on.
using Resources = std::vector<std::string_view>;
inline Resources ResourcesOf(const v1::CreateCellRequest& r) { return {r.cell_id()}; }
inline Resources ResourcesOf(const v1::GetCellRequest& r) { return {r.name()}; }
inline Resources ResourcesOf(const v1::ListCellsRequest&) { return {}; }
inline Resources ResourcesOf(const v1::CreateSessionRequest& r) { return {r.parent()}; }
inline Resources ResourcesOf(const v1::GetSessionRequest& r) { return {r.name()}; }
inline Resources ResourcesOf(const v1::ListSessionsRequest& r) { return {r.parent()}; }
inline Resources ResourcesOf(const v1::CloseSessionRequest& r) { return {r.name()}; }
inline Resources ResourcesOf(const v1::AddPointsRequest& r) { return {r.parent()}; }
inline Resources ResourcesOf(const v1::ListPointsRequest& r) { return {r.parent()}; }
inline Resources ResourcesOf(const v1::ExcludePointRequest& r) { return {r.name()}; }
inline Resources ResourcesOf(const v1::SolveSessionRequest& r) { return {r.name()}; }
inline Resources ResourcesOf(const v1::ListCalibrationsRequest& r) { return {r.parent()}; }
inline Resources ResourcesOf(const v1::GetCalibrationRequest& r) { return {r.name()}; }
inline Resources ResourcesOf(const v1::ActivateCalibrationRequest& r) { return {r.name()}; }
inline Resources ResourcesOf(const v1::RejectCalibrationRequest& r) { return {r.name()}; }
inline Resources ResourcesOf(const v1::CompareCalibrationsRequest& r) {
  return {r.name_a(), r.name_b()};
}
inline Resources ResourcesOf(const v1::WatchCalibrationsRequest& r) { return {r.parent()}; }
inline Resources ResourcesOf(const v1::ListAuditEventsRequest& r) { return {r.parent()}; }

// Runs one handler body: with tokens, authenticates the call and checks that
// its role may call `method` on the cells of `resources_of()`; exceptions
// become INTERNAL, and one log line is written with the method, the cell
// (which the body sets), the status code and the duration (handler.cc).
grpc::Status RunHandler(const char* method, grpc::ServerContext* context, const TokenStore* tokens,
                        const std::function<Resources()>& resources_of,
                        const std::function<grpc::Status(std::string& cell)>& body);

template <typename Request, typename Body>
grpc::Status HandclaspServiceImpl::Run(const char* method, grpc::ServerContext* context,
                                       const Request* request, Body&& body) {
  return RunHandler(
      method, context, options_.tokens, [request] { return ResourcesOf(*request); },
      std::forward<Body>(body));
}

// Who is calling: the authenticated token's name when the server has
// tokens; otherwise the unauthenticated "x-handclasp-actor" metadata.
std::string Actor(const grpc::ServerContext* context);

// CANCELLED: the call was cancelled or its deadline passed before anything
// was written.
grpc::Status Cancelled();

}  // namespace handclasp::server
