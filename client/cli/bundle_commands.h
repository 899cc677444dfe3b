// Replayable bundles: everything needed to reproduce a stored calibration
// offline, in one JSON file.
//
//   handclasp bundle export --cell ID --version N -o FILE.json
//       the cell, the session, every point of the session (with its raw
//       controller poses and its exclusion), the calibration as stored
//       (model, estimator, options, result, point set and its SHA-256) and
//       the versions of the program that wrote the bundle
//   handclasp solve --bundle FILE.json
//       replays it offline: checks the point set's SHA-256 against the
//       bundled points, solves them again with the stored model, estimator
//       and options, and compares with the stored result: "bit for bit"
//       (every number of R and t equal) or "within tolerance" (R entries
//       within kReplayTolerance, t within kReplayTolerance_mm) exit 0;
//       otherwise exit 1 ("does not reproduce"), 2 for a bundle that is not
//       one or whose points do not match their hash.
//
// The bundle (format 1) is a JSON object:
//   bundle_format  1
//   program        {name, version, ceres, eigen, compiler}: who wrote it
//   cell, session  the resources' proto JSON
//   calibration    the calibration's proto JSON (FULL view)
//   points         every point of the session, proto JSON, id order
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "client/cli/global_options.h"

namespace handclasp::cli {

inline constexpr double kReplayTolerance = 1e-12;    // rotation matrix entries
inline constexpr double kReplayTolerance_mm = 1e-9;  // translation

// `bundle export`.
void AddBundleCommand(CLI::App& app, GlobalOptions& global, int& exit_code);
// `solve --bundle FILE` (solve_command.cc calls it).
int RunBundleReplay(const std::string& path, const GlobalOptions& global);

}  // namespace handclasp::cli
