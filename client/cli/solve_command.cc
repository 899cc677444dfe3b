#include "client/cli/solve_command.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/solution_json.h"
#include "core/model.h"
#include "core/rotation.h"

namespace handclasp::cli {
namespace {

// Flags of `solve`, bound by CLI11; shared with the callback.
struct SolveFlags {
  std::string points_path;
  std::string mount;
  std::string method = "optimal";
  double tilt_deg = 0;
  CLI::Option* points_option = nullptr;
  CLI::Option* mount_option = nullptr;
  CLI::Option* tilt_option = nullptr;
  // The server form will add: std::string cell, session; bool validate_only.
};

std::string Fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  std::string text = buffer;
  // "-0.000" after rounding reads as a sign error; print "0.000".
  if (text[0] == '-' && text.find_first_not_of("-0.") == std::string::npos) {
    text.erase(0, 1);
  }
  return text;
}

std::string PadLeft(const std::string& s, size_t width) {
  return s.size() >= width ? s : std::string(width - s.size(), ' ') + s;
}

std::string PadRight(const std::string& s, size_t width) {
  return s.size() >= width ? s : s + std::string(width - s.size(), ' ');
}

// "x 1303.300   y -102.300   z 1386.300" with the numbers right-aligned to a
// common width, so the rows of the summary line up.
std::string LabeledValues(const char* const labels[3], const double values[3],
                          int decimals) {
  std::string numbers[3];
  size_t width = 0;
  for (int i = 0; i < 3; ++i) {
    numbers[i] = Fixed(values[i], decimals);
    width = std::max(width, numbers[i].size());
  }
  std::string out;
  for (int i = 0; i < 3; ++i) {
    if (i > 0) out += "   ";
    out += std::string(labels[i]) + " " + PadLeft(numbers[i], width);
  }
  return out;
}

// Message for a core error, pointing into the file when the core names a row.
std::string DescribeCoreError(const Status& status,
                              const io::PointsFile& file) {
  if (status.row() >= 0 &&
      static_cast<size_t>(status.row()) < file.lines.size()) {
    std::string message = file.Where(status.row()) + ": ";
    if (!status.field().empty()) message += "field " + status.field() + ": ";
    return message + status.message();
  }
  return file.source + ": " + status.message();
}

int RunOfflineSolve(const SolveFlags& flags, const GlobalOptions& global) {
  if (flags.mount_option->count() == 0) {
    PrintError(
        "--mount MODEL is required with --points (e.g. floor:wall, "
        "floor:floor, general)");
    return kExitInvalidArgument;
  }
  std::optional<double> tilt_override;
  if (flags.tilt_option->count() > 0) {
    if (!std::isfinite(flags.tilt_deg)) {
      PrintError("--tilt-deg must be a finite angle in degrees (0..180)");
      return kExitInvalidArgument;
    }
    tilt_override = flags.tilt_deg;
  }
  StatusOr<Model> model = ParseModel(flags.mount, tilt_override);
  if (!model.ok()) {
    PrintError("--mount " + flags.mount +
               (tilt_override ? " --tilt-deg " + Fixed(*tilt_override, 6)
                              : std::string()) +
               ": " + model.status().message());
    return ExitCodeFor(model.status().code());
  }
  StatusOr<EstimatorKind> estimator = ParseEstimatorKind(flags.method);
  if (!estimator.ok()) {
    PrintError("--method " + flags.method + ": " +
               estimator.status().message());
    return ExitCodeFor(estimator.status().code());
  }

  StatusOr<io::PointsFile> file = io::ReadPointsCsv(flags.points_path);
  if (!file.ok()) {
    PrintError(file.status().message());
    return ExitCodeFor(file.status().code());
  }

  Problem problem{file->points, *model};
  StatusOr<Solution> solution = Solve(problem, *estimator);
  if (!solution.ok()) {
    PrintError(DescribeCoreError(solution.status(), *file));
    return ExitCodeFor(solution.status().code());
  }

  if (global.json()) {
    nlohmann::json j = SolutionToJson(*solution);
    j["input"] = flags.points_path;
    std::cout << j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace)
              << "\n";
  } else {
    std::cout << "handclasp solve: " << file->source << "\n\n"
              << FormatSolutionTable(*solution, &*file);
  }
  std::cout.flush();
  if (!std::cout) {
    PrintError("cannot write the result to stdout");
    return kExitOther;
  }
  return kExitOk;
}

}  // namespace

std::string FormatSolutionTable(const Solution& solution,
                                const io::PointsFile* points) {
  std::ostringstream out;
  const size_t label_width = 24;
  auto row = [&](const std::string& label, const std::string& value) {
    out << PadRight(label, label_width) << value << "\n";
  };

  std::string family = solution.model.family.Describe();
  if (solution.model.tilt_deg) {
    char tilt[32];
    std::snprintf(tilt, sizeof(tilt), "%g", *solution.model.tilt_deg);
    family += ", tilt " + std::string(tilt) + " deg";
  }
  row("model", solution.model.name);
  row("rotation family", family + " (" +
                             std::to_string(solution.free_parameters) +
                             " free parameters)");
  row("estimator", std::string(EstimatorName(solution.estimator)));
  std::string solver = solution.summary.method;
  if (solution.summary.iterations > 0) {
    const int n = solution.summary.iterations;
    solver +=
        ", " + std::to_string(n) + (n == 1 ? " iteration" : " iterations");
  }
  solver += solution.summary.converged ? ", converged" : ", NOT CONVERGED";
  row("solver", solver);
  row("points used", std::to_string(solution.points_used));
  out << "\n";

  const Eigen::Vector3d& t = solution.b1_t_b2_mm;
  const double t_values[3] = {t.x(), t.y(), t.z()};
  const char* const t_labels[3] = {"x", "y", "z"};
  row("translation (mm)", LabeledValues(t_labels, t_values, 3));

  const EulerZyz e = EulerZyzFromMatrix(solution.b1_R_b2);
  const double e_values[3] = {RadToDeg(e.phi_rad), RadToDeg(e.theta_rad),
                              RadToDeg(e.psi_rad)};
  const char* const e_labels[3] = {"phi", "theta", "psi"};
  row("rotation ZYZ (deg)", LabeledValues(e_labels, e_values, 4));

  const Eigen::Vector4d q = QuaternionWxyzFromMatrix(solution.b1_R_b2);
  std::string quaternion;
  for (int i = 0; i < 4; ++i) {
    if (i > 0) quaternion += "  ";
    quaternion += PadLeft(Fixed(q[i], 8), 11);
  }
  row("quaternion (w x y z)", quaternion);

  row("rms residual (mm)", Fixed(solution.rms_mm, 3));
  std::string max_residual = Fixed(solution.max_residual_mm, 3);
  const std::vector<double>& residuals = solution.residuals_mm;
  if (!residuals.empty()) {
    const size_t worst = static_cast<size_t>(
        std::max_element(residuals.begin(), residuals.end()) -
        residuals.begin());
    max_residual += "  (point " + std::to_string(worst + 1);
    if (points != nullptr && worst < points->lines.size()) {
      max_residual += ", line " + std::to_string(points->lines[worst]);
    }
    max_residual += ")";
  }
  row("max residual (mm)", max_residual);
  out << "\n";

  // Per-point residuals, right-aligned under their headers.
  std::vector<std::string> index_col, line_col, residual_col;
  for (size_t i = 0; i < residuals.size(); ++i) {
    index_col.push_back(std::to_string(i + 1));
    line_col.push_back(points != nullptr && i < points->lines.size()
                           ? std::to_string(points->lines[i])
                           : "-");
    residual_col.push_back(Fixed(residuals[i], 3));
  }
  auto width_of = [](const std::vector<std::string>& column, size_t header) {
    size_t w = header;
    for (const std::string& s : column) w = std::max(w, s.size());
    return w;
  };
  const size_t w_index = width_of(index_col, 1);
  const size_t w_line = width_of(line_col, 4);
  const size_t w_residual = width_of(residual_col, 11);
  out << PadLeft("#", w_index) << "  " << PadLeft("line", w_line) << "  "
      << PadLeft("residual_mm", w_residual) << "\n";
  for (size_t i = 0; i < residuals.size(); ++i) {
    out << PadLeft(index_col[i], w_index) << "  "
        << PadLeft(line_col[i], w_line) << "  "
        << PadLeft(residual_col[i], w_residual) << "\n";
  }
  if (!solution.summary.report.empty()) {
    out << "\nsolver report: " << solution.summary.report << "\n";
  }
  return out.str();
}

void AddSolveCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto flags = std::make_shared<SolveFlags>();
  CLI::App* command = NewCommand(
      app, "solve",
      "Estimate robot 2's base frame in robot 1's (b1_T_b2) from handclasp "
      "points. Offline: --points FILE.csv --mount MODEL.");

  flags->points_option = command->add_option(
      "--points", flags->points_path,
      "CSV of handclasp points with columns p1_x,p1_y,p1_z,p2_x,p2_y,p2_z "
      "(mm); solves offline, without a server");
  flags->mount_option = command->add_option(
      "--mount", flags->mount,
      "installation model ROBOT1:ROBOT2, each floor|wall|ceiling|"
      "tilted:<deg>|unknown, or general (e.g. floor:wall)");
  command
      ->add_option("--method", flags->method,
                   "estimator: optimal (least squares over the model's "
                   "rotation family) or paper (Gan, Dai, Dong 2014)")
      ->capture_default_str();
  flags->tilt_option = command->add_option(
      "--tilt-deg", flags->tilt_deg,
      "known relative tilt of the two base z axes, degrees (0..180); "
      "overrides the tilt the mounts imply");
  // The server form (--cell ID --session SID [--validate-only]) adds its
  // flags here and its branch in the callback below.

  command->callback([flags, &global, &exit_code] {
    if (flags->points_option->count() > 0) {
      exit_code = RunOfflineSolve(*flags, global);
      return;
    }
    PrintError(
        "give --points FILE for an offline solve or --cell/--session for a "
        "server solve");
    exit_code = kExitInvalidArgument;
  });
}

}  // namespace handclasp::cli
