#include "client/cli/offline_solve.h"

#include <array>
#include <cmath>
#include <iostream>
#include <optional>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/text_format.h"
#include "core/model.h"
#include "core/tolerances.h"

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
  AddImportPoseOptions(&command, &flags.poses, "0,0,0");
  command.add_option("--estimate-tools", flags.estimate_tools,
                     "estimate these robots' tool offsets with the base frame: 1, 2 or 1,2 "
                     "(needs flange poses in the file: pose1_*/pose2_* columns)");
  flags.tool_sigma_option = command.add_option(
      "--tool-sigma-mm", flags.tool_sigma_mm,
      "with --estimate-tools: the nominal offsets are known to this standard deviation per "
      "axis, mm (a prior); without it the offsets are estimated freely");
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

namespace {

Status Invalid(const std::string& message) {
  return InvalidArgument(ErrorKind::kBadOption, message);
}

}  // namespace

Status ParseEstimateTools(const OfflineSolveFlags& flags, std::array<bool, 2>& estimate) {
  if (flags.estimate_tools.empty()) {
    if (flags.tool_sigma_option->count() > 0) {
      return Invalid(
          "--tool-sigma-mm is the prior of estimated tool offsets: give "
          "--estimate-tools 1, 2 or 1,2 with it");
    }
    return Status::Ok();
  }
  auto list = ParseNumberList(flags.estimate_tools, "--estimate-tools");
  if (!list.ok()) return list.status();
  for (double robot : *list) {
    if (robot != 1 && robot != 2) {
      return Invalid("--estimate-tools \"" + flags.estimate_tools +
                     "\": name the robots whose tool offsets to estimate: 1, 2 or 1,2");
    }
    estimate[static_cast<int>(robot) - 1] = true;
  }
  if (flags.tool_sigma_option->count() > 0 &&
      !(std::isfinite(flags.tool_sigma_mm) && flags.tool_sigma_mm >= tol::kMinToolSigma_mm &&
        flags.tool_sigma_mm <= tol::kMaxSigma_mm)) {
    return Invalid("--tool-sigma-mm must be a number of millimetres from 0.001 to 1000");
  }
  return Status::Ok();
}

namespace {

// The points file: tip points, or flange poses (pose_input.h) whose tips use
// the nominal offsets. Estimated offsets need the poses of their robot.
StatusOr<PosePointsFile> ReadSolveFile(const OfflineSolveFlags& flags,
                                       const std::array<bool, 2>& estimate) {
  StatusOr<std::string> text = io::ReadTextFile(flags.points_path);
  if (!text.ok()) return text.status();
  const Eigen::Vector3d no_tool[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  auto file = ParsePointsOrPosesCsv(*text, flags.points_path, flags.poses, no_tool);
  if (!file.ok()) return file.status();
  for (int k = 0; k < 2; ++k) {
    if (estimate[k] && !file->has_pose[k]) {
      const std::string n = std::to_string(k + 1);
      return Invalid(flags.points_path + ": --estimate-tools " + n +
                     " needs the flange poses of robot " + n + ", but the file gives its tool " +
                     "tips (p" + n + "_x,p" + n + "_y,p" + n + "_z): give pose" + n + "_x,pose" +
                     n + "_y,pose" + n + "_z and the orientation (e.g. pose" + n + "_a,pose" + n +
                     "_b,pose" + n + "_c with --convention" + n + " kuka) instead");
    }
  }
  return file;
}

// The joint problem of a pose file (core's ToolProblemFromTips), with the
// file's lines in the errors and --tool-sigma-mm as the priors.
StatusOr<ToolProblem> MakeToolProblem(const PosePointsFile& file,
                                      const std::array<bool, 2>& estimate,
                                      const OfflineSolveFlags& flags, const Model& model,
                                      const SolveOptions& options) {
  auto problem = ToolProblemFromTips(file.points, file.pose, estimate);
  if (!problem.ok()) {
    const Status& s = problem.status();
    const std::string k = s.field().find('1') != std::string::npos ? "1" : "2";
    return Invalid(file.Where(s.row()) + ": tool" + k +
                   "_x,_y,_z differ from the first row's: estimating robot " + k +
                   "'s tool offset needs one nominal offset for the whole file");
  }
  problem->model = model;
  problem->options = options;
  for (int k = 0; k < 2; ++k) {
    if (estimate[k] && flags.tool_sigma_option->count() > 0) {
      problem->tools[k].prior_sigma_mm = flags.tool_sigma_mm;
    }
  }
  return problem;
}

}  // namespace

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

  std::array<bool, 2> estimate = {false, false};
  if (Status s = ParseEstimateTools(flags, estimate); !s.ok()) {
    PrintError(s.message());
    return ExitCodeFor(s.code());
  }
  StatusOr<PosePointsFile> file = ReadSolveFile(flags, estimate);
  if (!file.ok()) {
    PrintError(file.status().message());
    return ExitCodeFor(file.status().code());
  }

  out.file = *file;
  out.problem = Problem{out.file.points, *model, options};
  out.request = SolveRequestInfo{*estimator, options};
  if (estimate[0] || estimate[1]) {
    auto tool_problem = MakeToolProblem(*file, estimate, flags, *model, options);
    if (!tool_problem.ok()) {
      PrintError(tool_problem.status().message());
      return ExitCodeFor(tool_problem.status().code());
    }
    out.tool_problem = std::move(*tool_problem);
  }
  StatusOr<Solution> solution = out.tool_problem ? SolveWithTools(*out.tool_problem, *estimator)
                                                 : Solve(out.problem, *estimator);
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
