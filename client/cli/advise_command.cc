#include "client/cli/advise_command.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <sstream>
#include <vector>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/offline_solve.h"
#include "client/cli/solution_json.h"
#include "client/cli/text_format.h"

namespace handclasp::cli {
namespace {

constexpr int kMinCount = 1;
constexpr int kMaxCount = 50;

struct AdviseFlags {
  OfflineSolveFlags offline;
  std::string workspace;
  int count = 3;
  CLI::Option* workspace_option = nullptr;
};

std::string Trim(const std::string& s) {
  const size_t begin = s.find_first_not_of(" \t");
  if (begin == std::string::npos) return "";
  const size_t end = s.find_last_not_of(" \t");
  return s.substr(begin, end - begin + 1);
}

nlohmann::json IntervalsJson(const Uncertainty& u) {
  return {
      {"translation_ci95_mm",
       u.available ? Vector3Json(u.translation_ci95_mm) : nlohmann::json(nullptr)},
      {"rotation_ci95_deg",
       u.available ? FiniteOrNull(u.rotation_ci95_deg) : nlohmann::json(nullptr)},
  };
}

std::string Interval(const Uncertainty& u, int axis) {
  if (!u.available) return "n/a";
  const double value = axis < 3 ? u.translation_ci95_mm[axis] : u.rotation_ci95_deg;
  return std::isfinite(value) ? Fixed(value, axis < 3 ? 3 : 4) : "infinite";
}

std::string FormatAdviceTable(const OfflineSolve& solve, const Advice& advice,
                              bool default_workspace) {
  std::ostringstream out;
  const size_t label_width = 26;
  auto row = [&](const std::string& label, const std::string& value) {
    out << PadRight(label, label_width) << value << "\n";
  };
  const Solution& solution = solve.solution;
  row("model", solution.model.name);
  std::string estimator(EstimatorName(solution.estimator));
  if (solve.request.method_requested != solution.estimator) {
    estimator += " (requested " + std::string(EstimatorName(solve.request.method_requested)) + ")";
  }
  row("estimator", estimator);
  row("points used", std::to_string(solution.points_used));
  const Workspace& ws = advice.workspace;
  std::string box;
  const char* const xyz[3] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i) {
    if (i > 0) box += "   ";
    box += std::string(xyz[i]) + " " + Fixed(ws.min_mm[i], 1) + " .. " + Fixed(ws.max_mm[i], 1);
  }
  row("workspace (mm)", box);
  row("",
      default_workspace ? "(default: the points' bounding box grown 50%)" : "(from --workspace)");
  out << "\n";

  out << "suggested handclasps: robot 1 frame (mm); robot 2 frame through the current estimate "
         "(mm), to help jog robot 2\n";
  std::vector<std::vector<std::string>> cells;
  const std::vector<std::string> header = {"#", "b1_x", "b1_y", "b1_z", "b2_x", "b2_y", "b2_z"};
  for (size_t k = 0; k < advice.b1_p_mm.size(); ++k) {
    std::vector<std::string> line = {std::to_string(k + 1)};
    for (int i = 0; i < 3; ++i) line.push_back(Fixed(advice.b1_p_mm[k][i], 1));
    for (int i = 0; i < 3; ++i) line.push_back(Fixed(advice.b2_p_mm[k][i], 1));
    cells.push_back(line);
  }
  std::vector<size_t> widths;
  for (size_t c = 0; c < header.size(); ++c) {
    size_t w = header[c].size();
    for (const auto& line : cells) w = std::max(w, line[c].size());
    widths.push_back(w);
  }
  auto print_line = [&](const std::vector<std::string>& line) {
    for (size_t c = 0; c < line.size(); ++c) {
      out << (c == 0 ? "" : c == 4 ? "    " : "  ") << PadLeft(line[c], widths[c]);
    }
    out << "\n";
  };
  print_line(header);
  for (const auto& line : cells) print_line(line);
  out << "\n";

  const std::string predicted = "after +" + std::to_string(advice.b1_p_mm.size());
  const size_t w_current = 10;
  const size_t w_predicted = std::max<size_t>(10, predicted.size());
  out << PadRight("95% intervals", label_width) << PadLeft("current", w_current) << "  "
      << PadLeft(predicted, w_predicted) << "\n";
  const char* const labels[4] = {"translation x +- (mm)", "translation y +- (mm)",
                                 "translation z +- (mm)", "rotation bound (deg)"};
  for (int i = 0; i < 4; ++i) {
    out << PadRight(labels[i], label_width) << PadLeft(Interval(advice.current, i), w_current)
        << "  " << PadLeft(Interval(advice.predicted, i), w_predicted) << "\n";
  }
  if (!solution.tools.empty()) {
    out << "\ntool offsets (estimated with the base frame):\n";
    for (const std::string& line : AdviseToolOrientations(solution.tools)) {
      out << "  " << line << "\n";
    }
  }
  if (!solution.warnings.empty()) {
    out << "\n";
    for (const std::string& warning : solution.warnings) out << "warning: " << warning << "\n";
  }
  return out.str();
}

nlohmann::json AdviceJson(const OfflineSolve& solve, const Advice& advice, int count,
                          bool default_workspace) {
  nlohmann::json suggestions = nlohmann::json::array();
  for (size_t k = 0; k < advice.b1_p_mm.size(); ++k) {
    suggestions.push_back(
        {{"b1_p_mm", Vector3Json(advice.b1_p_mm[k])}, {"b2_p_mm", Vector3Json(advice.b2_p_mm[k])}});
  }
  nlohmann::json j;
  j["model"] = solve.solution.model.name;
  j["estimator"] = std::string(EstimatorName(solve.solution.estimator));
  j["method_requested"] = std::string(EstimatorName(solve.request.method_requested));
  j["input"] = solve.file.source;
  j["count"] = count;
  j["workspace"] = {{"min_mm", Vector3Json(advice.workspace.min_mm)},
                    {"max_mm", Vector3Json(advice.workspace.max_mm)},
                    {"default", default_workspace}};
  j["suggestions"] = suggestions;
  j["current"] = IntervalsJson(advice.current);
  j["predicted"] = IntervalsJson(advice.predicted);
  j["tool_orientations"] = AdviseToolOrientations(solve.solution.tools);
  j["warnings"] = solve.solution.warnings;
  return j;
}

int RunAdvise(const AdviseFlags& flags, const GlobalOptions& global) {
  if (flags.offline.points_option->count() == 0) {
    PrintError("advise needs --points FILE.csv (and --mount MODEL)");
    return kExitInvalidArgument;
  }
  // The advice's own flags first, so that a typo is reported before a solve.
  AdviceOptions options;
  options.count = flags.count;
  if (flags.count < kMinCount || flags.count > kMaxCount) {
    PrintError("--count must be between " + std::to_string(kMinCount) + " and " +
               std::to_string(kMaxCount));
    return kExitInvalidArgument;
  }
  if (flags.workspace_option->count() > 0) {
    StatusOr<Workspace> workspace = ParseWorkspace(flags.workspace);
    if (!workspace.ok()) {
      PrintError(workspace.status().message());
      return ExitCodeFor(workspace.status().code());
    }
    options.workspace = *workspace;
  }

  OfflineSolve solve;
  if (int code = RunOfflineSolve(flags.offline, solve); code != kExitOk) return code;

  StatusOr<Advice> advice = Advise(solve.problem, solve.solution, options);
  if (!advice.ok()) {
    PrintError(advice.status().message());
    return ExitCodeFor(advice.status().code());
  }

  const bool default_workspace = !options.workspace.has_value();
  if (global.json()) {
    PrintWarnings(solve.solution);
    if (!PrintJson(AdviceJson(solve, *advice, flags.count, default_workspace))) {
      PrintError("cannot write the result to stdout");
      return kExitOther;
    }
    return kExitOk;
  }
  std::cout << "handclasp advise: " << solve.file.source << "\n\n"
            << FormatAdviceTable(solve, *advice, default_workspace);
  std::cout.flush();
  if (!std::cout) {
    PrintError("cannot write the result to stdout");
    return kExitOther;
  }
  return kExitOk;
}

}  // namespace

StatusOr<Workspace> ParseWorkspace(const std::string& text) {
  const std::string what = "--workspace " + text + ": ";
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(text);
  while (std::getline(in, field, ',')) fields.push_back(Trim(field));
  if (!text.empty() && text.back() == ',') fields.emplace_back();
  if (fields.size() != 6) {
    return InvalidArgument(ErrorKind::kBadOption,
                           what + "expected 6 numbers xmin,xmax,ymin,ymax,zmin,zmax (mm), got " +
                               std::to_string(fields.size()) + " field" +
                               (fields.size() == 1 ? "" : "s"));
  }
  static const char* const kNames[6] = {"xmin", "xmax", "ymin", "ymax", "zmin", "zmax"};
  double values[6];
  for (int i = 0; i < 6; ++i) {
    const std::string& f = fields[i];
    char* end = nullptr;
    errno = 0;
    values[i] = f.empty() ? 0 : std::strtod(f.c_str(), &end);
    if (f.empty() || end != f.c_str() + f.size() || errno == ERANGE || !std::isfinite(values[i])) {
      return InvalidArgument(ErrorKind::kBadOption,
                             what + kNames[i] + " \"" + f + "\" is not a finite number (mm)");
    }
  }
  Workspace ws;
  for (int axis = 0; axis < 3; ++axis) {
    ws.min_mm[axis] = values[2 * axis];
    ws.max_mm[axis] = values[2 * axis + 1];
    if (ws.min_mm[axis] > ws.max_mm[axis]) {
      return InvalidArgument(ErrorKind::kBadOption, what + kNames[2 * axis] + " " +
                                                        Short(ws.min_mm[axis]) +
                                                        " is greater than " + kNames[2 * axis + 1] +
                                                        " " + Short(ws.max_mm[axis]));
    }
  }
  return ws;
}

void AddAdviseCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto flags = std::make_shared<AdviseFlags>();
  CLI::App* command =
      NewCommand(app, "advise",
                 "Suggest where to put the next handclasps so that the 95% intervals of the "
                 "calibration shrink the most: --points FILE.csv --mount MODEL [--count K] "
                 "[--workspace xmin,xmax,ymin,ymax,zmin,zmax].");
  AddOfflineSolveFlags(*command, flags->offline);
  flags->workspace_option = command->add_option(
      "--workspace", flags->workspace,
      "box in robot 1's frame to place the suggestions in, mm: xmin,xmax,ymin,ymax,zmin,zmax "
      "(default: the points' bounding box grown 50%)");
  command->add_option("--count", flags->count, "number of suggested positions (1..50)")
      ->capture_default_str();

  command->callback([flags, &global, &exit_code] { exit_code = RunAdvise(*flags, global); });
}

}  // namespace handclasp::cli
