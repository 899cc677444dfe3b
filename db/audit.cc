#include "db/audit.h"

namespace handclasp::db::internal {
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

}  // namespace handclasp::db::internal
