// The audit log's write side: one row per change, appended inside the
// change's own transaction (so both land or neither does). Internal to db/.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "core/status.h"
#include "db/sqlite_connection.h"
#include "db/store.h"
#include "db/store_contract.h"  // AuditRecord, JsonObject, AddRequestId

namespace handclasp::db::internal {

Status AppendAudit(Connection& c, const AuditRecord& record);

}  // namespace handclasp::db::internal
