// HandclaspServiceImpl: a cell's audit log (ListAuditEvents).
#include <string>

#include "core/resource_names.h"
#include "server/convert.h"
#include "server/handler.h"
#include "server/service.h"
#include "server/status_map.h"
#include "server/validate.h"

namespace handclasp::server {

using grpc::ServerContext;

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
