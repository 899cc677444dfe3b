#include "db/request_log.h"

#include <map>

#include "core/resource_names.h"

namespace handclasp::db::internal {
namespace {

// The logged request's per-field digests (content_fields).
StatusOr<std::map<std::string, std::string>> LoggedFields(Connection& c, const std::string& cell_id,
                                                          const RequestKey& key) {
  StatusOr<StatementRef> st = c.Prepare(
      "SELECT j.key, j.value FROM request_log r, json_each(r.content_fields) j "
      "WHERE r.cell_id = ?1 AND r.request_id = ?2");
  if (!st.ok()) return st.status();
  Status bound = (*st)->BindAll(cell_id, key.request_id);
  if (!bound.ok()) return bound;
  std::map<std::string, std::string> logged;
  while (true) {
    StatusOr<bool> row = (*st)->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    std::string field = (*st)->Text(0);
    logged[field] = (*st)->Text(1);
  }
  Status columns = (*st)->CheckColumns();
  if (!columns.ok()) return columns;
  return logged;
}

}  // namespace

StatusOr<std::optional<LoggedRequest>> FindLoggedRequest(Connection& c, const std::string& cell_id,
                                                         RequestMethod method,
                                                         const RequestKey& key) {
  if (key.request_id.empty()) return std::optional<LoggedRequest>();
  LoggedRequest logged;
  std::string logged_method;
  {
    StatusOr<StatementRef> st = c.Prepare(
        "SELECT method, content_sha256, resource, result_key, create_time "
        "FROM request_log WHERE cell_id = ?1 AND request_id = ?2");
    if (!st.ok()) return st.status();
    Status bound = (*st)->BindAll(cell_id, key.request_id);
    if (!bound.ok()) return bound;
    StatusOr<bool> row = (*st)->Step();
    if (!row.ok()) return row.status();
    if (!*row) return std::optional<LoggedRequest>();
    logged_method = (*st)->Text(0);
    logged.content_sha256 = (*st)->Text(1);
    logged.resource = (*st)->Text(2);
    logged.result_key = (*st)->Int64(3);
    logged.create_time_us = (*st)->Int64(4);
    Status columns = (*st)->CheckColumns();
    if (!columns.ok()) return columns;
  }
  StatusOr<RequestMethod> parsed = ParseRequestMethod(logged_method);
  if (!parsed.ok()) return parsed.status();
  logged.cell_id = cell_id;
  logged.request_id = key.request_id;
  logged.method = *parsed;
  Status replay =
      CheckReplay(cell_id, method, key, logged, [&] { return LoggedFields(c, cell_id, key); });
  if (!replay.ok()) return replay;
  return std::optional<LoggedRequest>(std::move(logged));
}

Status LogRequest(Connection& c, const std::string& cell_id, RequestMethod method,
                  const RequestKey& key, const std::string& resource, int64_t result_key,
                  int64_t time_us) {
  if (key.request_id.empty()) return OkStatus();
  StatusOr<StatementRef> st = c.Prepare(
      "INSERT INTO request_log (cell_id, request_id, method, content_sha256, "
      "content_fields, resource, result_key, create_time) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
  if (!st.ok()) return st.status();
  Status bound =
      (*st)->BindAll(cell_id, key.request_id, RequestMethodName(method), key.content_sha256,
                     FieldDigestsJson(key), resource, result_key, time_us);
  if (!bound.ok()) return bound;
  Status run = (*st)->Run();
  if (!run.ok()) return run.Annotated("logging request_id '" + key.request_id + "'");
  return OkStatus();
}

}  // namespace handclasp::db::internal
