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

}  // namespace handclasp::db
