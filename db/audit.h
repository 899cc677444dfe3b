// The audit log's write side: one row per change, appended inside the
// change's own transaction (so both land or neither does). Internal to db/.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "core/status.h"
#include "db/sqlite_connection.h"
#include "db/store.h"

namespace handclasp::db::internal {

// A flat JSON object of strings and integers, for an event's details.
class JsonObject {
 public:
  JsonObject& Add(std::string_view key, std::string_view text);
  JsonObject& Add(std::string_view key, int64_t number);
  // nullopt is written as null.
  JsonObject& Add(std::string_view key, std::optional<int64_t> number);
  std::string str() const { return body_ + "}"; }

 private:
  void Key(std::string_view key);
  std::string body_ = "{";
};

struct AuditRecord {
  std::string_view cell_id;
  int64_t time_us = 0;
  std::string_view actor;
  std::string_view peer;
  const char* action = "";
  std::string resource;
  std::string details_json = "{}";
};

Status AppendAudit(Connection& c, const AuditRecord& record);

// Adds "request_id" to an event's details when the change carried one.
void AddRequestId(JsonObject& details, const RequestKey& request);

}  // namespace handclasp::db::internal
