// The store's record types (db/store.h): what is not inline there.
#include "db/store.h"

namespace handclasp::db {

const char* CalibrationStateName(CalibrationState state) {
  switch (state) {
    case CalibrationState::kCandidate:
      return "CANDIDATE";
    case CalibrationState::kActive:
      return "ACTIVE";
    case CalibrationState::kSuperseded:
      return "SUPERSEDED";
    case CalibrationState::kRejected:
      return "REJECTED";
  }
  return "UNKNOWN";
}

const char* RequestMethodName(RequestMethod method) {
  switch (method) {
    case RequestMethod::kCreateSession:
      return "CreateSession";
    case RequestMethod::kCloseSession:
      return "CloseSession";
    case RequestMethod::kExcludePoint:
      return "ExcludePoint";
    case RequestMethod::kSolveSession:
      return "SolveSession";
    case RequestMethod::kActivateCalibration:
      return "ActivateCalibration";
    case RequestMethod::kRejectCalibration:
      return "RejectCalibration";
  }
  return "UNKNOWN";
}

}  // namespace handclasp::db
