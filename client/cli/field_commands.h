// The field-workflow commands of `handclasp` (they talk to handclaspd):
//
//   export --cell ID (--version N | --active) --convention abb|kuka|fanuc|yaskawa|zyz
//       robot 2's base frame in robot 1's, as a controller's base-frame
//       screen takes it (export_command.cc)
//   point convert --pose1 ... --convention1 C [--tool1 D] [--pose2 ...]
//       offline: the handclasp point(s) of controller poses (pose_input.h)
//
// and the pose input of `point add` (--pose1/--convention1/--tool1, ...) and
// `point import` (pose columns), which service_commands.cc calls.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "client/cli/global_options.h"
#include "client/cli/pose_input.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::cli {

// Registers export and recalibrate on `app` and convert on the existing
// `point` command (call after AddServiceCommands).
void AddFieldCommands(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddExportCommand(CLI::App& app, GlobalOptions& global, int& exit_code);
// `point convert` on the `point` command.
void AddPointConvertCommand(CLI::App& point, GlobalOptions& global, int& exit_code);

// `point add`: fills point->b1_p_mm / b2_p_mm from --p1/--p2 or from
// --pose1/--pose2 (then also robot1_pose / robot2_pose). A pose without
// --toolk uses the session's tool offset (one GetSession call). Returns an
// exit status; kExitOk when the point is complete.
int FillPointPositions(const std::string& p1, const std::string& p2, const PointPoseFlags& poses,
                       const std::string& session_name, const GlobalOptions& global,
                       v1::Point* point);

// `point import`: reads a CSV of p1_*/p2_* and/or pose columns
// (pose_input.h); prints the error and returns its exit status on failure.
int LoadImportFile(const std::string& path, const PointPoseFlags& defaults,
                   const std::string& session_name, const GlobalOptions& global,
                   PosePointsFile* out);
// Sets robot1_pose / robot2_pose of `point` from row `row` when given.
void SetImportPoses(const PosePointsFile& file, size_t row, v1::Point* point);

}  // namespace handclasp::cli
