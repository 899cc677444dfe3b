// The request log's two halves, internal to db/: finding an earlier request
// under a request id (and refusing a reused id), and appending the record
// of a write, both inside the caller's transaction on the caller's
// connection. Inside the write transaction the lookup cannot race another
// writer (BEGIN IMMEDIATE holds the write lock), so of two concurrent calls
// with one id exactly one writes and the other replays it.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "core/status.h"
#include "db/sqlite_connection.h"
#include "db/store.h"
#include "db/store_contract.h"  // CheckRequestKey, CheckReplay

namespace handclasp::db::internal {

// The earlier request under key.request_id in the cell; nullopt when the id
// is new or empty. kInvalidArgument, naming the id, the first call and what
// differs, when it served another method or other content.
StatusOr<std::optional<LoggedRequest>> FindLoggedRequest(Connection& c, const std::string& cell_id,
                                                         RequestMethod method,
                                                         const RequestKey& key);

// Appends the record of a write that just happened (nothing for an empty
// id): `resource` and `result_key` as in LoggedRequest.
Status LogRequest(Connection& c, const std::string& cell_id, RequestMethod method,
                  const RequestKey& key, const std::string& resource, int64_t result_key,
                  int64_t time_us);

}  // namespace handclasp::db::internal
