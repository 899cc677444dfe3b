#include "client/cli/offline_solve.h"

#include <cmath>
#include <iostream>
#include <optional>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/text_format.h"
#include "core/model.h"

namespace handclasp::cli {

void AddOfflineSolveFlags(CLI::App& command, OfflineSolveFlags& flags) {
  flags.points_option =
      command.add_option("--points", flags.points_path,
                         "CSV of handclasp points with columns p1_x,p1_y,p1_z,p2_x,p2_y,p2_z "
                         "(mm); solves offline, without a server");
  flags.mount_option =
      command.add_option("--mount", flags.mount,
                         "installation model ROBOT1:ROBOT2, each floor|wall|ceiling|"
                         "tilted:<deg>|unknown, or general (e.g. floor:wall)");
  command
      .add_option("--method", flags.method,
                  "estimator: auto (robust when there are at least 4 points more than the "
                  "model needs, optimal otherwise), optimal (least squares over the model's "
                  "rotation family), robust (optimal with outliers left out) or paper (Gan, "
                  "Dai, Dong 2014)")
      ->capture_default_str();
  flags.tilt_option =
      command.add_option("--tilt-deg", flags.tilt_deg,
                         "known relative tilt of the two base z axes, degrees (0..180); "
                         "overrides the tilt the mounts imply");
  flags.sigma_option = command.add_option(
      "--sigma-mm", flags.sigma_mm,
      "a-priori per-coordinate tool-tip error of each robot, mm; the 95% intervals then "
      "use it instead of the residual scale");
  flags.tilt_sigma_option = command.add_option(
      "--tilt-sigma-deg", flags.tilt_sigma_deg,
      "treat the installation tilt as a soft prior of this standard deviation, degrees, "
      "instead of a hard constraint (optimal and robust methods)");
}

std::string DescribeCoreError(const Status& status, const io::PointsFile& file) {
  if (status.row() >= 0 && static_cast<size_t>(status.row()) < file.lines.size()) {
    std::string message = file.Where(status.row()) + ": ";
    if (!status.field().empty()) message += "field " + status.field() + ": ";
    return message + status.message();
  }
  // Option errors name the flag; the file has nothing to do with them.
  if (status.kind() == ErrorKind::kBadOption) return status.message();
  return file.source + ": " + status.message();
}

int RunOfflineSolve(const OfflineSolveFlags& flags, OfflineSolve& out) {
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
               (tilt_override ? " --tilt-deg " + Fixed(*tilt_override, 6) : std::string()) + ": " +
               model.status().message());
    return ExitCodeFor(model.status().code());
  }
  StatusOr<EstimatorKind> estimator = ParseEstimatorKind(flags.method);
  if (!estimator.ok()) {
    PrintError("--method " + flags.method + ": " + estimator.status().message());
    return ExitCodeFor(estimator.status().code());
  }
  SolveOptions options;
  if (flags.sigma_option->count() > 0) options.sigma_mm = flags.sigma_mm;
  if (flags.tilt_sigma_option->count() > 0) options.tilt_sigma_deg = flags.tilt_sigma_deg;
  // Before the file is read, so that a bad flag is reported as such.
  if (Status s = ValidateOptions(options); !s.ok()) {
    PrintError(s.message());
    return ExitCodeFor(s.code());
  }

  StatusOr<io::PointsFile> file = io::ReadPointsCsv(flags.points_path);
  if (!file.ok()) {
    PrintError(file.status().message());
    return ExitCodeFor(file.status().code());
  }

  out.file = std::move(*file);
  out.problem = Problem{out.file.points, *model, options};
  out.request = SolveRequestInfo{*estimator, options};
  StatusOr<Solution> solution = Solve(out.problem, *estimator);
  if (!solution.ok()) {
    PrintError(DescribeCoreError(solution.status(), out.file));
    return ExitCodeFor(solution.status().code());
  }
  out.solution = std::move(*solution);
  return kExitOk;
}

nlohmann::json OfflineSolutionJson(const OfflineSolve& solve) {
  nlohmann::json j = SolutionToJson(solve.solution, solve.request);
  const std::vector<int>& lines = solve.file.lines;
  auto line_of = [&lines](int index) {
    return index >= 0 && static_cast<size_t>(index) < lines.size() ? nlohmann::json(lines[index])
                                                                   : nlohmann::json(nullptr);
  };
  j["input"] = solve.file.source;
  nlohmann::json outlier_lines = nlohmann::json::array();
  for (int i : solve.solution.outliers) outlier_lines.push_back(line_of(i));
  j["outlier_lines"] = outlier_lines;
  if (j["robust"].is_object()) {
    for (nlohmann::json& entry : j["robust"]["outliers"]) {
      entry["line"] = line_of(entry["index"].get<int>());
    }
  }
  return j;
}

void PrintWarnings(const Solution& solution) {
  for (const std::string& warning : solution.warnings) {
    std::cerr << "handclasp: warning: " << warning << "\n";
  }
}

bool PrintJson(const nlohmann::json& j) {
  std::cout << j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
  std::cout.flush();
  return static_cast<bool>(std::cout);
}

}  // namespace handclasp::cli
