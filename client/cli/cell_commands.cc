// `handclasp cell create|get|list`: the robot cells on the server.
#include <cerrno>
#include <cmath>
#include <cstdlib>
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

// "X,Y,Z" (mm) -> vector; false when not three finite numbers.
bool ParseXyz(const std::string& text, v1::Vector3* out) {
  double values[3];
  size_t start = 0;
  for (int i = 0; i < 3; ++i) {
    const size_t comma = text.find(',', start);
    if ((i < 2) != (comma != std::string::npos)) return false;
    const std::string part =
        text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (part.empty()) return false;
    char* end = nullptr;
    errno = 0;
    values[i] = std::strtod(part.c_str(), &end);
    while (end != nullptr && (*end == ' ' || *end == '\t')) ++end;
    if (end == part.c_str() || *end != '\0' || errno == ERANGE || !std::isfinite(values[i])) {
      return false;
    }
    start = comma + 1;
  }
  out->set_x(values[0]);
  out->set_y(values[1]);
  out->set_z(values[2]);
  return true;
}

std::string CellTable(const std::vector<v1::Cell>& cells) {
  std::vector<std::vector<std::string>> rows;
  rows.reserve(cells.size());
  for (const auto& c : cells) {
    rows.push_back({LastSegment(c.name()), c.robot1().mount(), c.robot2().mount(),
                    c.robot1().model(), c.robot2().model(), LocalTime(c.create_time()),
                    c.created_by()});
  }
  return FormatTable(
      {"cell", "robot 1 mount", "robot 2 mount", "robot 1 model", "robot 2 model", "created", "by"},
      rows);
}

struct CellFlags {
  std::string cell, mount1, mount2, model1, model2, name1, name2, display_name, description;
  std::string tool1, tool2;
};

int RunCellCreate(const CellFlags& f, const GlobalOptions& global) {
  v1::Cell cell;
  cell.set_display_name(f.display_name);
  cell.set_description(f.description);
  cell.mutable_robot1()->set_mount(f.mount1);
  cell.mutable_robot2()->set_mount(f.mount2);
  cell.mutable_robot1()->set_model(f.model1);
  cell.mutable_robot2()->set_model(f.model2);
  cell.mutable_robot1()->set_display_name(f.name1);
  cell.mutable_robot2()->set_display_name(f.name2);
  if (!f.tool1.empty() && !ParseXyz(f.tool1, cell.mutable_robot1()->mutable_tool_offset_mm())) {
    PrintError("--tool1 \"" + f.tool1 + "\": expected X,Y,Z in mm (three finite numbers)");
    return kExitInvalidArgument;
  }
  if (!f.tool2.empty() && !ParseXyz(f.tool2, cell.mutable_robot2()->mutable_tool_offset_mm())) {
    PrintError("--tool2 \"" + f.tool2 + "\": expected X,Y,Z in mm (three finite numbers)");
    return kExitInvalidArgument;
  }
  client::Client client(Connection(global));
  const std::string id = StartsWith(f.cell, "cells/") ? f.cell.substr(6) : f.cell;
  auto created = client.CreateCell(id, cell);
  if (!created.ok()) return ReportServiceError("cell create " + id, created.status(), global);
  return Emit(global, CellToJson(*created),
              "created " + created->name() + "\n\n" + CellTable({*created}));
}

int RunCellGet(const CellFlags& f, const GlobalOptions& global) {
  client::Client client(Connection(global));
  auto cell = client.GetCell(CellName(f.cell));
  if (!cell.ok()) return ReportServiceError("cell get " + f.cell, cell.status(), global);
  return Emit(global, CellToJson(*cell), CellTable({*cell}));
}

int RunCellList(const GlobalOptions& global) {
  client::Client client(Connection(global));
  std::vector<v1::Cell> cells;
  v1::ListCellsRequest request;
  request.set_page_size(1000);
  do {
    auto page = client.ListCells(request);
    if (!page.ok()) return ReportServiceError("cell list", page.status(), global);
    cells.insert(cells.end(), page->cells().begin(), page->cells().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());
  nlohmann::json list = nlohmann::json::array();
  for (const auto& c : cells) list.push_back(CellToJson(c));
  return Emit(global, {{"cells", list}}, CellTable(cells));
}

}  // namespace

void AddCellCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<CellFlags>();
  CLI::App* cell = NewCommand(app, "cell", "Robot cells on the server: create, get, list.");
  cell->require_subcommand(1);

  CLI::App* create = NewCommand(*cell, "create", "Create a cell of two robots.");
  create->add_option("--cell", f->cell, "cell id, [a-z]([a-z0-9-]{0,61}[a-z0-9])?")->required();
  create
      ->add_option("--mount1", f->mount1, "robot 1 mount: floor|wall|ceiling|tilted:<deg>|unknown")
      ->required();
  create->add_option("--mount2", f->mount2, "robot 2 mount (same syntax)")->required();
  create->add_option("--model1", f->model1, "robot 1 model, e.g. \"ABB IRB 6700\"");
  create->add_option("--model2", f->model2, "robot 2 model");
  create->add_option("--name1", f->name1, "robot 1 display name");
  create->add_option("--name2", f->name2, "robot 2 display name");
  create->add_option("--tool1", f->tool1, "robot 1 tool-tip offset X,Y,Z in its flange frame, mm");
  create->add_option("--tool2", f->tool2, "robot 2 tool-tip offset X,Y,Z, mm");
  create->add_option("--display-name", f->display_name, "cell display name");
  create->add_option("--description", f->description, "free text notes");
  create->callback([f, &global, &exit_code] { exit_code = RunCellCreate(*f, global); });

  CLI::App* get = NewCommand(*cell, "get", "Show one cell.");
  get->add_option("--cell", f->cell, "cell id")->required();
  get->callback([f, &global, &exit_code] { exit_code = RunCellGet(*f, global); });

  CLI::App* list = NewCommand(*cell, "list", "List the cells, by name.");
  list->callback([&global, &exit_code] { exit_code = RunCellList(global); });
}

}  // namespace handclasp::cli
