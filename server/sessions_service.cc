// HandclaspServiceImpl: the sessions of a cell (CreateSession, GetSession,
// ListSessions, CloseSession).
#include <string>

#include "core/resource_names.h"
#include "server/convert.h"
#include "server/handler.h"
#include "server/request_identity.h"
#include "server/service.h"
#include "server/status_map.h"
#include "server/validate.h"

namespace handclasp::server {

using grpc::ServerContext;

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
    if (auto s = CheckNewSession(in, &session); !s.ok()) return s;
    if (auto s = CheckRequestId(request->request_id()); !s.ok()) return s;
    session.opened_by = Actor(context);
    if (context->IsCancelled()) return Cancelled();
    auto created = store_->CreateSession(session, context->peer(),
                                         CreateSessionKey(*request, cell_id, session));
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
    if (auto s = CheckRequestId(request->request_id()); !s.ok()) return s;
    if (context->IsCancelled()) return Cancelled();
    auto session = store_->CloseSession(cell_id, session_id, Actor(context), context->peer(),
                                        CloseSessionKey(*request, cell_id, session_id));
    if (!session.ok()) return ToGrpcStatus(session.status());
    *response = ToProto(*session);
    return grpc::Status::OK;
  });
}

}  // namespace handclasp::server
