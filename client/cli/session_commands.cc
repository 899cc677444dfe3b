// `handclasp session open|list|get|close`: the calibration sessions of a cell.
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

const char* SessionStateName(v1::Session::State state) {
  switch (state) {
    case v1::Session::OPEN:
      return "OPEN";
    case v1::Session::CLOSED:
      return "CLOSED";
    default:
      return "";
  }
}

std::string SessionTable(const std::vector<v1::Session>& sessions) {
  std::vector<std::vector<std::string>> rows;
  rows.reserve(sessions.size());
  for (const auto& s : sessions) {
    rows.push_back({LastSegment(s.name()), SessionStateName(s.state()),
                    s.robot1_mount() + ":" + s.robot2_mount(), std::to_string(s.point_count()),
                    std::to_string(s.excluded_count()), LocalTime(s.create_time()), s.opened_by(),
                    s.name()});
  }
  return FormatTable({"session", "state", "mounts", "points", "excluded", "opened", "by", "name"},
                     rows, {true, false, false, true, true, false, false, false});
}

struct SessionFlags {
  std::string cell, session, mount1, mount2, description, request_id;
};

int RunSessionOpen(const SessionFlags& f, const GlobalOptions& global) {
  client::Client client(Connection(global));
  v1::Session session;
  session.set_robot1_mount(f.mount1);
  session.set_robot2_mount(f.mount2);
  session.set_description(f.description);
  auto opened = client.CreateSession(CellName(f.cell), session, f.request_id);
  if (!opened.ok()) return ReportServiceError("session open in " + f.cell, opened.status(), global);
  return Emit(global, SessionToJson(*opened),
              "opened " + opened->name() + " (session " + LastSegment(opened->name()) + ")\n\n" +
                  SessionTable({*opened}));
}

int RunSessionList(const SessionFlags& f, const GlobalOptions& global) {
  client::Client client(Connection(global));
  std::vector<v1::Session> sessions;
  v1::ListSessionsRequest request;
  request.set_parent(CellName(f.cell));
  request.set_page_size(1000);
  do {
    auto page = client.ListSessions(request);
    if (!page.ok()) return ReportServiceError("session list " + f.cell, page.status(), global);
    sessions.insert(sessions.end(), page->sessions().begin(), page->sessions().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());
  nlohmann::json list = nlohmann::json::array();
  for (const auto& s : sessions) list.push_back(SessionToJson(s));
  return Emit(global, {{"sessions", list}}, SessionTable(sessions));
}

int RunSessionGetOrClose(const SessionFlags& f, const GlobalOptions& global, bool close) {
  if (f.session.empty()) {
    PrintError(std::string("session ") + (close ? "close" : "get") + " needs --session SID");
    return kExitInvalidArgument;
  }
  client::Client client(Connection(global));
  const std::string name = SessionName(f.cell, f.session);
  auto session = close ? client.CloseSession(name, f.request_id) : client.GetSession(name);
  if (!session.ok()) {
    return ReportServiceError(std::string("session ") + (close ? "close " : "get ") + name,
                              session.status(), global);
  }
  return Emit(
      global, SessionToJson(*session),
      (close ? "closed " + session->name() + "\n\n" : std::string()) + SessionTable({*session}));
}

}  // namespace

void AddSessionCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<SessionFlags>();
  CLI::App* session =
      NewCommand(app, "session", "Calibration sessions of a cell: open, list, get, close.");
  session->require_subcommand(1);

  CLI::App* open = NewCommand(*session, "open", "Open a session (state OPEN) in a cell.");
  open->add_option("--cell", f->cell, "cell id")->required();
  open->add_option("--mount1", f->mount1, "robot 1 mount for this session (default: the cell's)");
  open->add_option("--mount2", f->mount2, "robot 2 mount for this session (default: the cell's)");
  open->add_option("--description", f->description, "free text notes");
  AddRequestIdOption(open, &f->request_id);
  open->callback([f, &global, &exit_code] { exit_code = RunSessionOpen(*f, global); });

  CLI::App* list = NewCommand(*session, "list", "List a cell's sessions, newest first.");
  list->add_option("--cell", f->cell, "cell id")->required();
  list->callback([f, &global, &exit_code] { exit_code = RunSessionList(*f, global); });

  CLI::App* get = NewCommand(*session, "get", "Show one session.");
  get->add_option("--cell", f->cell, "cell id")->required();
  get->add_option("--session", f->session, "session id or name")->required();
  get->callback([f, &global, &exit_code] { exit_code = RunSessionGetOrClose(*f, global, false); });

  CLI::App* close = NewCommand(*session, "close", "Close a session (OPEN -> CLOSED).");
  close->add_option("--cell", f->cell, "cell id")->required();
  close->add_option("--session", f->session, "session id or name")->required();
  AddRequestIdOption(close, &f->request_id);
  close->callback([f, &global, &exit_code] { exit_code = RunSessionGetOrClose(*f, global, true); });
}

}  // namespace handclasp::cli
