// `handclasp audit --cell ID [--limit N] [--action A]`: the cell's audit log,
// newest first.
#include <cctype>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/service_commands.h"
#include "client/cli/service_json.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"

namespace handclasp::cli {
namespace {

struct AuditFlags {
  std::string cell;
  std::string action;
  int limit = 50;
};

std::string Lower(const std::string& s) {
  std::string out;
  for (char c : s) out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

nlohmann::json AuditEventToJson(const v1::AuditEvent& e) {
  // The details are JSON written by the server; kept as text if not.
  nlohmann::json details =
      nlohmann::json::parse(e.details_json(), nullptr, /*allow_exceptions=*/false);
  if (details.is_discarded()) details = e.details_json();
  return {{"sequence", e.sequence()}, {"cell", e.cell()},  {"time", TimeJson(e.event_time())},
          {"actor", e.actor()},       {"peer", e.peer()},  {"action", e.action()},
          {"resource", e.resource()}, {"details", details}};
}

int RunAudit(const AuditFlags& f, const GlobalOptions& global) {
  if (f.limit < 0) {
    PrintError("--limit must be >= 0 (0 = the whole log)");
    return kExitInvalidArgument;
  }
  v1::ListAuditEventsRequest request;
  request.set_parent(CellName(f.cell));
  request.set_page_size(1000);
  client::Client client(Connection(global));
  std::vector<v1::AuditEvent> events;
  const std::string wanted = Lower(f.action);
  do {
    auto page = client.ListAuditEvents(request);
    if (!page.ok()) return ReportServiceError("audit " + request.parent(), page.status(), global);
    for (const auto& e : page->events()) {
      if (!wanted.empty() && Lower(e.action()) != wanted) continue;
      if (f.limit > 0 && static_cast<int>(events.size()) >= f.limit) break;
      events.push_back(e);
    }
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty() &&
           (f.limit == 0 || static_cast<int>(events.size()) < f.limit));

  nlohmann::json list = nlohmann::json::array();
  std::vector<std::vector<std::string>> rows;
  for (const auto& e : events) {
    list.push_back(AuditEventToJson(e));
    rows.push_back({std::to_string(e.sequence()), LocalTime(e.event_time()), e.actor(), e.peer(),
                    e.action(), e.resource(), e.details_json()});
  }
  const std::string table =
      events.empty()
          ? "no audit events\n"
          : FormatTable({"seq", "time", "actor", "peer", "action", "resource", "details"}, rows,
                        {true, false, false, false, false, false, false});
  return Emit(global, {{"events", list}}, table);
}

}  // namespace

void AddAuditCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<AuditFlags>();
  CLI::App* audit = NewCommand(
      app, "audit",
      "A cell's audit log, newest first: every change, who made it, when and from where.");
  audit->add_option("--cell", f->cell, "cell id")->required();
  audit->add_option("--limit", f->limit, "show at most this many events (0 = all; default 50)");
  audit->add_option("--action", f->action,
                    "only this action, e.g. ActivateCalibration, AddPoints (any case)");
  audit->callback([f, &global, &exit_code] { exit_code = RunAudit(*f, global); });
}

}  // namespace handclasp::cli
