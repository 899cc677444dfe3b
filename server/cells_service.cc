// HandclaspServiceImpl: the cells (CreateCell, GetCell, ListCells).
#include <string>

#include "core/resource_names.h"
#include "server/convert.h"
#include "server/handler.h"
#include "server/service.h"
#include "server/status_map.h"
#include "server/validate.h"

namespace handclasp::server {

using grpc::ServerContext;

grpc::Status HandclaspServiceImpl::CreateCell(ServerContext* context,
                                              const v1::CreateCellRequest* request,
                                              v1::Cell* response) {
  return Run("CreateCell", context, request, [&](std::string& cell_id) {
    cell_id = request->cell_id();
    db::Cell cell;
    if (auto s = CheckCreateCell(*request, &cell); !s.ok()) return s;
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

}  // namespace handclasp::server
