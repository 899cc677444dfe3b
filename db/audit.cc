#include "db/audit.h"

#include <cstdio>

namespace handclasp::db::internal {
namespace {

void AppendJsonString(std::string_view text, std::string* out) {
  out->push_back('"');
  for (const char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    switch (c) {
      case '"':
        *out += "\\\"";
        break;
      case '\\':
        *out += "\\\\";
        break;
      case '\n':
        *out += "\\n";
        break;
      case '\r':
        *out += "\\r";
        break;
      case '\t':
        *out += "\\t";
        break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", c);
          *out += buf;
        } else {
          out->push_back(ch);
        }
    }
  }
  out->push_back('"');
}

}  // namespace

void JsonObject::Key(std::string_view key) {
  if (body_.size() > 1) body_ += ",";
  AppendJsonString(key, &body_);
  body_ += ":";
}

JsonObject& JsonObject::Add(std::string_view key, std::string_view text) {
  Key(key);
  AppendJsonString(text, &body_);
  return *this;
}

JsonObject& JsonObject::Add(std::string_view key, int64_t number) {
  Key(key);
  body_ += std::to_string(number);
  return *this;
}

JsonObject& JsonObject::Add(std::string_view key, std::optional<int64_t> number) {
  if (number.has_value()) return Add(key, *number);
  Key(key);
  body_ += "null";
  return *this;
}

Status AppendAudit(Connection& c, const AuditRecord& r) {
  StatusOr<StatementRef> st = c.Prepare(
      "INSERT INTO audit_events (cell_id, event_time, actor, peer, action, "
      "resource, details) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)");
  if (!st.ok()) return st.status();
  Status bound =
      (*st)->BindAll(r.cell_id, r.time_us, r.actor, r.peer, r.action, r.resource, r.details_json);
  if (!bound.ok()) return bound;
  Status run = (*st)->Run();
  if (!run.ok()) {
    return run.Annotated("writing the audit event of " + r.resource);
  }
  return OkStatus();
}

void AddRequestId(JsonObject& details, const RequestKey& request) {
  if (!request.request_id.empty()) details.Add("request_id", request.request_id);
}

}  // namespace handclasp::db::internal
