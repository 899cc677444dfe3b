// The field-workflow commands of `handclasp` (they talk to handclaspd):
//
//   export --cell ID (--version N | --active) --convention abb|kuka|fanuc|yaskawa|zyz
//       robot 2's base frame in robot 1's, as a controller's base-frame
//       screen takes it (export_command.cc)
//   recalibrate --cell ID --session SID [--max-rms-mm X] [--max-ci-mm X]
//       [--max-drift-mm X] [--max-drift-deg X] [--activate]
//       solve, check acceptance limits against the active calibration,
//       activate / leave CANDIDATE / reject; exit 0 or 10
//       (recalibrate_command.cc)
//   point convert --pose1 ... --convention1 C [--tool1 D] [--pose2 ...]
//       offline: the handclasp point(s) of controller poses (pose_input.h)
//
// The pose input of `point add` and `point import` is in point_pose_input.h.
// This header needs no generated proto code, so main.cc includes it in every
// build (field_commands_stub.cc without the service).
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "client/cli/global_options.h"

namespace handclasp::cli {

// Registers export and recalibrate on `app` and convert on the existing
// `point` command (call after AddServiceCommands).
void AddFieldCommands(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddExportCommand(CLI::App& app, GlobalOptions& global, int& exit_code);
void AddRecalibrateCommand(CLI::App& app, GlobalOptions& global, int& exit_code);
// `point convert` on the `point` command.
void AddPointConvertCommand(CLI::App& point, GlobalOptions& global, int& exit_code);

}  // namespace handclasp::cli
