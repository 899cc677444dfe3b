// `handclasp history|show|activate|reject|compare`: the calibrations of a
// cell (the server's `solve` is RunServiceSolve in service_commands.cc).
#include <google/protobuf/util/time_util.h>

#include <cctype>
#include <cmath>
#include <cstdint>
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
#include "client/cli/text_format.h"

namespace handclasp::cli {
namespace {

using google::protobuf::util::TimeUtil;

bool ParseTime(const std::string& text, google::protobuf::Timestamp* out) {
  return TimeUtil::FromString(text, out);
}

std::string HistoryTable(const std::vector<v1::Calibration>& calibrations) {
  std::vector<std::vector<std::string>> rows;
  for (const auto& c : calibrations) {
    const auto& t = c.b1_t_b2_mm();
    rows.push_back({std::to_string(c.version()), StateName(c.state()), c.model().name(),
                    std::to_string(c.points_used()), Fixed(c.rms_mm(), 3), Xyz(t, 2),
                    LocalTime(c.create_time()), c.author(), c.label()});
  }
  return FormatTable({"version", "state", "model", "points", "rms (mm)", "translation x, y, z (mm)",
                      "created", "author", "label"},
                     rows, {true, false, false, true, true, true, false, false, false});
}

struct CalibrationFlags {
  std::string cell, since, until, state, at, reason, from, to, request_id;
  int64_t version = 0;
  bool active = false;
  double radius_mm = 0;
  CLI::Option* version_option = nullptr;
  CLI::Option* at_option = nullptr;
};

int RunHistory(const CalibrationFlags& f, const GlobalOptions& global) {
  v1::ListCalibrationsRequest request;
  request.set_parent(CellName(f.cell));
  request.set_page_size(1000);
  request.set_view(v1::FULL);
  if (!f.since.empty() && !ParseTime(f.since, request.mutable_since_time())) {
    PrintError("--since \"" + f.since + "\": expected an RFC 3339 time, e.g. 2024-05-01T12:00:00Z");
    return kExitInvalidArgument;
  }
  if (!f.until.empty() && !ParseTime(f.until, request.mutable_until_time())) {
    PrintError("--until \"" + f.until + "\": expected an RFC 3339 time, e.g. 2024-05-01T12:00:00Z");
    return kExitInvalidArgument;
  }
  if (!f.state.empty()) {
    std::string upper;
    for (char c : f.state) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    v1::CalibrationState state;
    if (!v1::CalibrationState_Parse(upper, &state) || state == v1::CALIBRATION_STATE_UNSPECIFIED) {
      PrintError("--state " + f.state + ": expected candidate, active, superseded or rejected");
      return kExitInvalidArgument;
    }
    request.set_state(state);
  }
  client::Client client(Connection(global));
  std::vector<v1::Calibration> calibrations;
  do {
    auto page = client.ListCalibrations(request);
    if (!page.ok()) return ReportServiceError("history " + f.cell, page.status(), global);
    calibrations.insert(calibrations.end(), page->calibrations().begin(),
                        page->calibrations().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());
  nlohmann::json list = nlohmann::json::array();
  for (const auto& c : calibrations) list.push_back(CalibrationToJson(c));
  return Emit(global, {{"calibrations", list}},
              calibrations.empty() ? "no calibrations\n" : HistoryTable(calibrations));
}

int RunShow(const CalibrationFlags& f, const GlobalOptions& global) {
  const bool by_version = f.version_option->count() > 0;
  if (by_version == f.active) {
    PrintError("show needs exactly one of --version N and --active");
    return kExitInvalidArgument;
  }
  if (f.at_option->count() > 0 && !f.active) {
    PrintError("--at is only meaningful with --active");
    return kExitInvalidArgument;
  }
  v1::GetCalibrationRequest request;
  request.set_name(CalibrationName(f.cell, by_version ? std::to_string(f.version) : "active"));
  if (!f.at.empty() && !ParseTime(f.at, request.mutable_active_time())) {
    PrintError("--at \"" + f.at + "\": expected an RFC 3339 time, e.g. 2024-05-01T12:00:00Z");
    return kExitInvalidArgument;
  }
  client::Client client(Connection(global));
  auto calibration = client.GetCalibration(request);
  if (!calibration.ok()) {
    return ReportServiceError("show " + request.name() + (f.at.empty() ? "" : " at " + f.at),
                              calibration.status(), global);
  }
  return Emit(global, CalibrationToJson(*calibration), FormatCalibrationTable(*calibration));
}

int RunActivateOrReject(const CalibrationFlags& f, const GlobalOptions& global, bool activate) {
  const std::string name = CalibrationName(f.cell, std::to_string(f.version));
  client::Client client(Connection(global));
  auto calibration = activate ? client.ActivateCalibration(name, f.reason, f.request_id)
                              : client.RejectCalibration(name, f.reason, f.request_id);
  if (!calibration.ok()) {
    return ReportServiceError(std::string(activate ? "activate " : "reject ") + name,
                              calibration.status(), global);
  }
  return Emit(global, CalibrationToJson(*calibration),
              calibration->name() + " is now " + StateName(calibration->state()) + "\n");
}

int RunCompare(const CalibrationFlags& f, const GlobalOptions& global) {
  if (!std::isfinite(f.radius_mm) || f.radius_mm < 0) {
    PrintError("--radius-mm must be a finite radius >= 0 (0 = the server default, 2000 mm)");
    return kExitInvalidArgument;
  }
  v1::CompareCalibrationsRequest request;
  request.set_name_a(CalibrationName(f.cell, f.from));
  request.set_name_b(CalibrationName(f.cell, f.to));
  request.set_workspace_radius_mm(f.radius_mm);
  client::Client client(Connection(global));
  auto response = client.CompareCalibrations(request);
  if (!response.ok()) {
    return ReportServiceError("compare " + request.name_a() + " with " + request.name_b(),
                              response.status(), global);
  }
  const auto& r = *response;
  const std::vector<std::vector<std::string>> rows = {
      {"from", r.name_a()},
      {"to", r.name_b()},
      {"translation change (mm)", Xyz(r.delta_translation_mm())},
      {"translation distance (mm)", Fixed(r.translation_distance_mm(), 3)},
      {"e_tran (mm)", Fixed(r.e_tran_mm(), 3)},
      {"rotation change (deg)", Fixed(r.delta_rotation_deg(), 5)},
      {"e_rot (deg)", Fixed(r.e_rot_deg(), 5)},
      {"workspace radius (mm)", Fixed(r.workspace_radius_mm(), 1)},
      {"max displacement (mm)", Fixed(r.max_displacement_mm(), 3)},
      {"  at p (mm)", Xyz(r.max_displacement_point_mm(), 1)},
  };
  return Emit(global, CompareToJson(r), FormatTable({"quantity", "value"}, rows));
}

}  // namespace

void AddCalibrationCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  {
    auto f = std::make_shared<CalibrationFlags>();
    CLI::App* history =
        NewCommand(app, "history", "A cell's calibrations, newest first, optionally filtered.");
    history->add_option("--cell", f->cell, "cell id")->required();
    history->add_option("--since", f->since, "only calibrations created at or after (RFC 3339)");
    history->add_option("--until", f->until, "only calibrations created before (RFC 3339)");
    history->add_option("--state", f->state, "candidate|active|superseded|rejected");
    history->callback([f, &global, &exit_code] { exit_code = RunHistory(*f, global); });
  }
  {
    auto f = std::make_shared<CalibrationFlags>();
    CLI::App* show = NewCommand(app, "show", "One calibration: by version, or the active one.");
    show->add_option("--cell", f->cell, "cell id")->required();
    f->version_option = show->add_option("--version", f->version, "version number 1, 2, ...");
    show->add_flag("--active", f->active, "the active calibration (now, or --at)");
    f->at_option =
        show->add_option("--at", f->at, "with --active: the one active at this time (RFC 3339)");
    show->callback([f, &global, &exit_code] { exit_code = RunShow(*f, global); });
  }
  for (const bool activate : {true, false}) {
    auto f = std::make_shared<CalibrationFlags>();
    CLI::App* command = NewCommand(app, activate ? "activate" : "reject",
                                   activate ? "Make a version ACTIVE (an older version: rollback)."
                                            : "Reject a version (it can then never be activated).");
    command->add_option("--cell", f->cell, "cell id")->required();
    command->add_option("--version", f->version, "version number")->required();
    command->add_option("--reason", f->reason, "why, recorded in the log")->required();
    AddRequestIdOption(command, &f->request_id);
    command->callback([f, &global, &exit_code, activate] {
      exit_code = RunActivateOrReject(*f, global, activate);
    });
  }
  {
    auto f = std::make_shared<CalibrationFlags>();
    CLI::App* compare = NewCommand(
        app, "compare",
        "Compare two calibrations: translation and rotation change, and the largest displacement "
        "of a point within a workspace sphere.");
    compare->add_option("--cell", f->cell, "cell id")->required();
    compare->add_option("--from", f->from, "version N or \"active\"")->required();
    compare->add_option("--to", f->to, "version M or \"active\"")->required();
    compare->add_option("--radius-mm", f->radius_mm,
                        "workspace sphere radius about the base origin, mm (0 = 2000)");
    compare->callback([f, &global, &exit_code] { exit_code = RunCompare(*f, global); });
  }
}

}  // namespace handclasp::cli
