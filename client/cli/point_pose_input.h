// The controller-pose input of `point add` (--pose1/--convention1/--tool1,
// --pose2/...) and `point import` (pose columns; the format is described in
// pose_input.h), called from point_commands.cc and defined in
// field_commands.cc.
#pragma once

#include <cstddef>
#include <string>

#include "client/cli/global_options.h"
#include "client/cli/pose_input.h"
#include "client/cli/pose_proto.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::cli {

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
// The raw flange poses of the file as text for the import's content-derived
// request id ("" when the file has none), so that a corrected pose is a new
// import even where the tip point did not change.
std::string PoseHashText(const PosePointsFile& file);
// Sets robot1_pose / robot2_pose of `point` from row `row` when given.
void SetImportPoses(const PosePointsFile& file, size_t row, v1::Point* point);

}  // namespace handclasp::cli
