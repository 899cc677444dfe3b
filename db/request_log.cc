#include "db/request_log.h"

#include <algorithm>
#include <map>
#include <vector>

#include "core/error_reason.h"
#include "core/resource_names.h"
#include "db/audit.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {
namespace {

// The fields whose digests differ between the logged request and `key`, in
// the order of `key` (then the ones only the log has).
StatusOr<std::vector<std::string>> DifferingFields(Connection& c, const std::string& cell_id,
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
  std::vector<std::string> differ;
  for (const auto& [field, digest] : key.field_digests) {
    auto it = logged.find(field);
    if (it == logged.end() || it->second != digest) differ.push_back(field);
    if (it != logged.end()) logged.erase(it);
  }
  for (const auto& [field, digest] : logged) differ.push_back(field);
  return differ;
}

std::string JoinFields(const std::vector<std::string>& fields) {
  std::string out;
  for (size_t i = 0; i < fields.size(); ++i) {
    if (i > 0) out += i + 1 == fields.size() ? " and " : ", ";
    out += fields[i];
  }
  return out;
}

StatusOr<RequestMethod> ParseMethod(const std::string& name) {
  for (RequestMethod m : {RequestMethod::kCreateSession, RequestMethod::kCloseSession,
                          RequestMethod::kExcludePoint, RequestMethod::kSolveSession,
                          RequestMethod::kActivateCalibration, RequestMethod::kRejectCalibration}) {
    if (name == RequestMethodName(m)) return m;
  }
  return DataLossError("the request log names an unknown method '" + name + "'");
}

}  // namespace

Status CheckRequestKey(const RequestKey& key) {
  if (key.request_id.size() > kMaxRequestIdLength) {
    return InvalidArgumentError("request_id is longer than " + std::to_string(kMaxRequestIdLength) +
                                " characters");
  }
  if (key.request_id.empty()) return OkStatus();
  if (!IsLowerHex64(key.content_sha256)) {
    return InvalidArgumentError(
        "the content hash of request_id '" + key.request_id +
        "' must be 64 lowercase hexadecimal digits (SHA-256 of the request without its id)");
  }
  for (const auto& field : key.field_digests) {
    if (field.first.empty()) {
      return InvalidArgumentError("a field digest of request_id '" + key.request_id +
                                  "' has no field name");
    }
  }
  return OkStatus();
}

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
  StatusOr<RequestMethod> parsed = ParseMethod(logged_method);
  if (!parsed.ok()) return parsed.status();
  logged.cell_id = cell_id;
  logged.request_id = key.request_id;
  logged.method = *parsed;
  const std::string first = "request_id '" + key.request_id + "' was already used in " +
                            CellName(cell_id) + " for " + logged_method + " (" + logged.resource +
                            ")";
  if (logged.method != method) {
    return InvalidArgumentError(first + ", not for " + RequestMethodName(method) +
                                "; give every call its own request_id")
        .set_reason(reason::kRequestIdReused);
  }
  if (logged.content_sha256 != key.content_sha256) {
    StatusOr<std::vector<std::string>> differ = DifferingFields(c, cell_id, key);
    if (!differ.ok()) return differ.status();
    std::string what = "different content";
    if (!differ->empty()) {
      what += ": " + JoinFields(*differ) + (differ->size() == 1 ? " differs" : " differ");
    }
    return InvalidArgumentError(first + " with " + what +
                                "; use a new request_id for a different request")
        .set_reason(reason::kRequestIdReused);
  }
  return std::optional<LoggedRequest>(std::move(logged));
}

Status LogRequest(Connection& c, const std::string& cell_id, RequestMethod method,
                  const RequestKey& key, const std::string& resource, int64_t result_key,
                  int64_t time_us) {
  if (key.request_id.empty()) return OkStatus();
  JsonObject fields;
  for (const auto& [field, digest] : key.field_digests) fields.Add(field, digest);
  StatusOr<StatementRef> st = c.Prepare(
      "INSERT INTO request_log (cell_id, request_id, method, content_sha256, "
      "content_fields, resource, result_key, create_time) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
  if (!st.ok()) return st.status();
  Status bound = (*st)->BindAll(cell_id, key.request_id, RequestMethodName(method),
                                key.content_sha256, fields.str(), resource, result_key, time_us);
  if (!bound.ok()) return bound;
  Status run = (*st)->Run();
  if (!run.ok()) return run.Annotated("logging request_id '" + key.request_id + "'");
  return OkStatus();
}

}  // namespace handclasp::db::internal
