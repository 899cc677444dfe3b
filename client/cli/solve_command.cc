#include "client/cli/solve_command.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>

#include "client/cli/bundle_commands.h"
#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/offline_solve.h"
#include "client/cli/service_commands.h"
#include "client/cli/solution_json.h"
#include "client/cli/text_format.h"
#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp::cli {
namespace {

// Flags of `solve`, bound by CLI11; shared with the callback.
struct SolveFlags {
  OfflineSolveFlags offline;
  // The server form (service_commands.h).
  std::string cell, session, label, request_id;
  bool validate_only = false;
  // Replay of a bundle (bundle_commands.h).
  std::string bundle;
};

ServiceSolveArgs ServiceSolveArgsFrom(const SolveFlags& flags) {
  ServiceSolveArgs args;
  args.cell = flags.cell;
  args.session = flags.session;
  args.method = flags.offline.method;
  if (flags.offline.tilt_option->count() > 0) args.tilt_deg = flags.offline.tilt_deg;
  if (flags.offline.sigma_option->count() > 0) args.sigma_mm = flags.offline.sigma_mm;
  if (flags.offline.tilt_sigma_option->count() > 0) {
    args.tilt_sigma_deg = flags.offline.tilt_sigma_deg;
  }
  args.validate_only = flags.validate_only;
  args.label = flags.label;
  args.request_id = flags.request_id;
  return args;
}

int RunOfflineSolveCommand(const SolveFlags& flags, const GlobalOptions& global) {
  OfflineSolve solve;
  if (int code = RunOfflineSolve(flags.offline, solve); code != kExitOk) return code;

  if (global.json()) {
    PrintWarnings(solve.solution);
    if (!PrintJson(OfflineSolutionJson(solve))) {
      PrintError("cannot write the result to stdout");
      return kExitOther;
    }
    return kExitOk;
  }
  std::cout << "handclasp solve: " << solve.file.source << "\n\n"
            << FormatSolutionTable(solve.solution, &solve.file, &solve.request);
  std::cout.flush();
  if (!std::cout) {
    PrintError("cannot write the result to stdout");
    return kExitOther;
  }
  return kExitOk;
}

std::string PointName(int index, const io::PointsFile* points) {
  std::string name = "point " + std::to_string(index + 1);
  if (points != nullptr && index >= 0 && static_cast<size_t>(index) < points->lines.size()) {
    name += " (line " + std::to_string(points->lines[index]) + ")";
  }
  return name;
}

}  // namespace

std::string FormatSolutionTable(const Solution& solution, const io::PointsFile* points,
                                const SolveRequestInfo* request) {
  std::ostringstream out;
  const size_t label_width = 26;
  auto row = [&](const std::string& label, const std::string& value) {
    out << PadRight(label, label_width) << value << "\n";
  };

  std::string family = solution.model.family.Describe();
  if (solution.model.tilt_deg) family += ", tilt " + Short(*solution.model.tilt_deg) + " deg";
  row("model", solution.model.name);
  row("rotation family",
      family + " (" + std::to_string(solution.free_parameters) + " free parameters)");
  std::string estimator(EstimatorName(solution.estimator));
  if (request != nullptr && request->method_requested != solution.estimator) {
    estimator += " (requested " + std::string(EstimatorName(request->method_requested)) + ")";
  }
  row("estimator", estimator);
  if (solution.robust) {
    const RobustInfo& info = *solution.robust;
    const size_t n = solution.outliers.size();
    row("robust fit", "scale " + Fixed(info.scale_mm, 3) + " mm, threshold " +
                          Fixed(info.threshold_mm, 3) + " mm, " + std::to_string(info.iterations) +
                          (info.iterations == 1 ? " iteration, " : " iterations, ") +
                          std::to_string(n) + (n == 1 ? " outlier" : " outliers"));
  }
  if (solution.robust && !solution.outliers.empty()) {
    // How many were left out against what chance alone leaves out, and the
    // worst few; the residual table below marks every one.
    const RobustInfo& info = *solution.robust;
    std::string outliers = std::to_string(solution.outliers.size()) + " of " +
                           std::to_string(solution.residuals_mm.size()) +
                           " left out (chance alone: about " + Fixed(info.expected_by_chance, 1) +
                           ", at most " + std::to_string(info.chance_upper_bound) + " in " +
                           Short(100 * tol::kChanceOutlierLevel) + "% of sets); worst: ";
    for (size_t k = 0; k < info.worst_outliers.size(); ++k) {
      const int i = info.worst_outliers[k];
      if (k > 0) outliers += ", ";
      outliers += PointName(i, points) + " " + Fixed(solution.residuals_mm[i], 3) + " mm";
    }
    row("outliers", outliers);
  }
  if (solution.tilt_prior) {
    std::string prior = "soft (fit over SO(3))";
    if (request != nullptr && request->options.tilt_sigma_deg) {
      prior = "sigma " + Short(*request->options.tilt_sigma_deg) + " deg about the model's tilt, " +
              prior;
    }
    row("tilt prior", prior);
  }
  std::string solver = solution.summary.method;
  if (solution.summary.iterations > 0) {
    const int n = solution.summary.iterations;
    solver += ", " + std::to_string(n) + (n == 1 ? " iteration" : " iterations");
  }
  solver += solution.summary.converged ? ", converged" : ", NOT CONVERGED";
  row("solver", solver);
  std::string used = std::to_string(solution.points_used);
  if (static_cast<size_t>(solution.points_used) != solution.residuals_mm.size()) {
    used += " of " + std::to_string(solution.residuals_mm.size());
  }
  row("points used", used);
  out << "\n";

  const char* const xyz[3] = {"x", "y", "z"};
  const Eigen::Vector3d& t = solution.b1_t_b2_mm;
  const double t_values[3] = {t.x(), t.y(), t.z()};
  row("translation (mm)", LabeledValues(xyz, t_values, 3));

  const EulerZyz e = EulerZyzFromMatrix(solution.b1_R_b2);
  const double e_values[3] = {RadToDeg(e.phi_rad), RadToDeg(e.theta_rad), RadToDeg(e.psi_rad)};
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
    const size_t worst = static_cast<size_t>(std::max_element(residuals.begin(), residuals.end()) -
                                             residuals.begin());
    max_residual += "  (point " + std::to_string(worst + 1);
    if (points != nullptr && worst < points->lines.size()) {
      max_residual += ", line " + std::to_string(points->lines[worst]);
    }
    max_residual += ")";
  }
  row("max residual (mm)", max_residual);
  out << "\n";

  // 95% intervals.
  const Uncertainty& u = solution.uncertainty;
  if (u.available) {
    const double ci[3] = {u.translation_ci95_mm.x(), u.translation_ci95_mm.y(),
                          u.translation_ci95_mm.z()};
    row("translation 95% +- (mm)", LabeledValues(xyz, ci, 3));
    row("rotation 95% bound (deg)", Fixed(u.rotation_ci95_deg, 4));
    std::string source = u.source + ": s " + Fixed(u.residual_sigma_mm, 3) + " mm per coordinate";
    if (std::isfinite(u.dof)) source += ", " + Short(u.dof) + " degrees of freedom";
    row("uncertainty from", source);
  } else {
    row("translation 95% +- (mm)", "not available (no redundancy: add points or give --sigma-mm)");
    row("rotation 95% bound (deg)", "not available");
  }

  // Tool offsets estimated with the base frame: the estimate, its correction
  // of the nominal offset, which is what the operator keys into the controller.
  for (const ToolEstimate& tool : solution.tools) {
    const std::string k = std::to_string(tool.robot);
    const double offset[3] = {tool.offset_mm.x(), tool.offset_mm.y(), tool.offset_mm.z()};
    const Eigen::Vector3d c = tool.offset_mm - tool.nominal_mm;
    const double correction[3] = {c.x(), c.y(), c.z()};
    const double ci[3] = {tool.ci95_mm.x(), tool.ci95_mm.y(), tool.ci95_mm.z()};
    row("tool " + k + " offset (mm)", LabeledValues(xyz, offset, 3));
    row("  correction (mm)", LabeledValues(xyz, correction, 3) + "  (against the nominal)");
    row("  95% +- (mm)",
        LabeledValues(xyz, ci, 3) + (tool.prior_sigma_mm
                                         ? "  (prior sigma " + Short(*tool.prior_sigma_mm) + " mm)"
                                         : std::string()));
    std::string determined;
    for (const ToolDirection& dir : tool.directions) {
      if (dir.observability == Observability::kGood) continue;
      if (!determined.empty()) determined += "; ";
      determined +=
          std::string(dir.observability == Observability::kWeak ? "weak" : "not observable") +
          " along (" + Fixed(dir.axis_flange.x(), 2) + ", " + Fixed(dir.axis_flange.y(), 2) + ", " +
          Fixed(dir.axis_flange.z(), 2) + ")";
    }
    row("  orientation spread",
        Fixed(tool.orientation_spread_deg, 1) + " deg" +
            (determined.empty() ? ", every component determined" : ": " + determined));
  }
  if (!solution.tools.empty()) out << "\n";

  // Diagnostics.
  const Diagnostics& d = solution.diagnostics;
  row("redundancy (3n - k)", std::to_string(d.redundancy));
  row("condition number",
      std::isfinite(d.condition_number) ? Fixed(d.condition_number, 2) : std::string("infinite"));
  if (d.weakest_direction) row("weakest direction", *d.weakest_direction);
  if (d.duplicate_count > 0) {
    // Counts, and the first few pairs as examples (a list of every pair would
    // grow with n^2 on a set of repeated pushes).
    std::string duplicates = std::to_string(d.duplicate_count) +
                             (d.duplicate_count == 1 ? " point repeats" : " points repeat") +
                             " an earlier position (" + std::to_string(d.duplicate_positions) +
                             (d.duplicate_positions == 1 ? " position" : " positions") + "): ";
    for (size_t k = 0; k < d.duplicate_points.size(); ++k) {
      if (k > 0) duplicates += "; ";
      duplicates += PointName(d.duplicate_points[k].second, points) + " = " +
                    PointName(d.duplicate_points[k].first, points);
    }
    if (static_cast<size_t>(d.duplicate_count) > d.duplicate_points.size()) duplicates += "; ...";
    row("duplicate points", duplicates);
  }
  if (d.installation_check) {
    const InstallationCheck& c = *d.installation_check;
    row("installation check", "declared tilt " + Fixed(c.declared_tilt_deg, 3) +
                                  " deg, estimated " + Fixed(c.estimated_tilt_deg, 3) + " +- " +
                                  Fixed(c.ci95_deg, 3) +
                                  " deg (95%): " + (c.consistent ? "consistent" : "INCONSISTENT"));
  }
  out << "\n";

  // Per-point residuals, right-aligned under their headers. The outlier
  // column is yes/no when the robust estimator decided, "-" otherwise.
  std::vector<bool> is_outlier(residuals.size(), false);
  for (int i : solution.outliers) {
    if (i >= 0 && static_cast<size_t>(i) < is_outlier.size()) is_outlier[i] = true;
  }
  std::vector<std::string> index_col, line_col, residual_col, outlier_col;
  for (size_t i = 0; i < residuals.size(); ++i) {
    index_col.push_back(std::to_string(i + 1));
    line_col.push_back(
        points != nullptr && i < points->lines.size() ? std::to_string(points->lines[i]) : "-");
    residual_col.push_back(Fixed(residuals[i], 3));
    outlier_col.emplace_back(is_outlier[i] ? "yes" : solution.robust ? "no" : "-");
  }
  auto width_of = [](const std::vector<std::string>& column, size_t header) {
    size_t w = header;
    for (const std::string& s : column) w = std::max(w, s.size());
    return w;
  };
  const size_t w_index = width_of(index_col, 1);
  const size_t w_line = width_of(line_col, 4);
  const size_t w_residual = width_of(residual_col, 11);
  const size_t w_outlier = width_of(outlier_col, 7);
  out << PadLeft("#", w_index) << "  " << PadLeft("line", w_line) << "  "
      << PadLeft("residual_mm", w_residual) << "  " << PadLeft("outlier", w_outlier) << "\n";
  for (size_t i = 0; i < residuals.size(); ++i) {
    out << PadLeft(index_col[i], w_index) << "  " << PadLeft(line_col[i], w_line) << "  "
        << PadLeft(residual_col[i], w_residual) << "  " << PadLeft(outlier_col[i], w_outlier)
        << "\n";
  }
  if (!solution.summary.report.empty()) {
    out << "\nsolver report: " << solution.summary.report << "\n";
  }
  if (!solution.warnings.empty()) {
    out << "\n";
    for (const std::string& warning : solution.warnings) out << "warning: " << warning << "\n";
  }
  return out.str();
}

void AddSolveCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto flags = std::make_shared<SolveFlags>();
  CLI::App* command = NewCommand(app, "solve",
                                 "Estimate robot 2's base frame in robot 1's (b1_T_b2) from "
                                 "handclasp points. Offline: --points FILE.csv --mount MODEL.");
  AddOfflineSolveFlags(*command, flags->offline);
  // The server form: --cell ID --session SID [--validate-only] [--label TEXT].
  command->add_option("--cell", flags->cell, "solve on the server: the cell id");
  command->add_option("--session", flags->session, "solve on the server: the session id");
  command->add_flag("--validate-only", flags->validate_only,
                    "with --cell/--session: solve but store nothing");
  command->add_option("--label", flags->label, "with --cell/--session: short note stored");
  command->add_option("--bundle", flags->bundle,
                      "replay a bundle (handclasp bundle export) offline and say whether it "
                      "reproduces the stored result");
  AddRequestIdOption(command, &flags->request_id);

  command->callback([flags, &global, &exit_code] {
    if (!flags->bundle.empty()) {
      exit_code = RunBundleReplay(flags->bundle, global);
      return;
    }
    if (flags->offline.points_option->count() > 0) {
      exit_code = RunOfflineSolveCommand(*flags, global);
      return;
    }
    if (!flags->cell.empty() || !flags->session.empty()) {
      ServiceSolveArgs args = ServiceSolveArgsFrom(*flags);
      if (Status s = ParseEstimateTools(flags->offline, args.estimate_tools); !s.ok()) {
        PrintError(s.message());
        exit_code = kExitInvalidArgument;
        return;
      }
      if (flags->offline.tool_sigma_option->count() > 0) {
        args.tool_sigma_mm = flags->offline.tool_sigma_mm;
      }
      exit_code = RunServiceSolve(args, global);
      return;
    }
    PrintError(
        "give --points FILE for an offline solve or --cell/--session for a "
        "server solve");
    exit_code = kExitInvalidArgument;
  });
}

}  // namespace handclasp::cli
