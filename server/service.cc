// HandclaspServiceImpl (service.h). The handlers live one file per resource
// group, each reading as check (validate.h), call (the store, db/, or the
// calibration core, core/) and convert (convert.h, status_map.h):
//
//   cells_service.cc         CreateCell, GetCell, ListCells
//   sessions_service.cc      CreateSession, GetSession, ListSessions, CloseSession
//   points_service.cc        AddPoints, ListPoints, ExcludePoint
//   calibrations_service.cc  SolveSession (its steps: solve.h; its solves run on
//                            the bounded pool, solve_pool.h), ListCalibrations,
//                            GetCalibration, ActivateCalibration,
//                            RejectCalibration, CompareCalibrations (compare.h)
//   watch_service.cc         WatchCalibrations, BeginShutdown
//   audit_service.cc         ListAuditEvents
//
// Every handler runs its body through Run (handler.h).
#include "server/service.h"

namespace handclasp::server {

HandclaspServiceImpl::HandclaspServiceImpl(db::Store* store, ServiceOptions options)
    : store_(store),
      options_(options),
      solve_pool_(std::make_unique<SolvePool>(options.solve_pool)) {}

void HandclaspServiceImpl::CancelSolves() { solve_pool_->CancelAll(); }

}  // namespace handclasp::server
