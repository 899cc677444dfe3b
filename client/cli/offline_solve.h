// The offline solve pipeline shared by `handclasp solve --points` and
// `handclasp advise`: the flags that describe a problem (--points, --mount,
// --method, --tilt-deg, --sigma-mm, --tilt-sigma-deg; with flange poses in
// the file --convention1/2, --tool1/2 and --estimate-tools, --tool-sigma-mm),
// their checks, reading the CSV file (tool-tip points, or flange poses as in
// pose_input.h), the core solve (core/estimator.h, or core/tool_fit.h when
// tool offsets are estimated) and the mapping of core errors to messages and
// exit statuses (exit_codes.h).
#pragma once

#include <CLI/CLI.hpp>
#include <array>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "client/cli/pose_input.h"
#include "client/cli/solution_json.h"
#include "client/io/points_csv.h"
#include "core/estimator.h"
#include "core/status.h"
#include "core/tool_fit.h"

namespace handclasp::cli {

// Flags of an offline solve, bound by CLI11.
struct OfflineSolveFlags {
  std::string points_path;
  std::string mount;
  std::string method = "auto";
  double tilt_deg = 0;
  double sigma_mm = 0;
  double tilt_sigma_deg = 0;
  // Flange poses in the file: file-wide conventions and nominal tool offsets.
  PointPoseFlags poses;
  // "1", "2" or "1,2": the tool offsets estimated with the base frame.
  std::string estimate_tools;
  double tool_sigma_mm = 0;
  CLI::Option* points_option = nullptr;
  CLI::Option* mount_option = nullptr;
  CLI::Option* tilt_option = nullptr;
  CLI::Option* sigma_option = nullptr;
  CLI::Option* tilt_sigma_option = nullptr;
  CLI::Option* tool_sigma_option = nullptr;
};

// Adds the flags above to `command`.
void AddOfflineSolveFlags(CLI::App& command, OfflineSolveFlags& flags);

// --estimate-tools (and --tool-sigma-mm's range): which robots' offsets to
// estimate. kInvalidArgument naming the flag on a bad value.
Status ParseEstimateTools(const OfflineSolveFlags& flags, std::array<bool, 2>& estimate);

// Everything an offline solve produced.
struct OfflineSolve {
  io::PointsFile file;  // with flange poses: the tips of the nominal offsets
  Problem problem;
  // Set when tool offsets were estimated (--estimate-tools).
  std::optional<ToolProblem> tool_problem;
  SolveRequestInfo request;
  Solution solution;
};

// Checks the flags, reads the file and solves. Returns kExitOk and fills
// `out`, or prints the error ("handclasp: error: ...") and returns its exit
// status.
int RunOfflineSolve(const OfflineSolveFlags& flags, OfflineSolve& out);

// Message for a core error, pointing into the file when the core names a row.
std::string DescribeCoreError(const Status& status, const io::PointsFile& file);

// SolutionToJson plus the file's context: `input` (the path),
// `outlier_lines` (file lines of `outliers`) and `line` in each
// robust.outliers entry.
nlohmann::json OfflineSolutionJson(const OfflineSolve& solve);

// "handclasp: warning: ..." on stderr for each warning of the solution (used
// with --format json, where stdout carries nothing but the JSON).
void PrintWarnings(const Solution& solution);

// Writes `j` and a newline to stdout; false when stdout failed.
bool PrintJson(const nlohmann::json& j);

}  // namespace handclasp::cli
