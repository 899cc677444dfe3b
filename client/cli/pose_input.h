// Handclasp points from controller poses (client/README.md, "Pose input"):
// a flange/TCP pose read off a robot controller in its own
// convention (core/conventions.h) plus a tool-tip offset d in the flange frame
// give the handclasp point position + R * d (TipPoint).
//
// Command line (`point add`, `point convert`), per robot k = 1, 2:
//   --posek V1,V2,...     the pose as the controller lists it: X,Y,Z mm then
//                         kuka A,B,C / fanuc W,P,R / yaskawa Rx,Ry,Rz /
//                         zyz phi,theta,psi (degrees), or abb q1,q2,q3,q4
//                         (7 values, q1 = w)
//   --conventionk NAME    abb | kuka | fanuc | yaskawa | zyz (required with --posek)
//   --toolk DX,DY,DZ      tool-tip offset in the flange frame, mm (default:
//                         the session's tool offset for that robot, or 0
//                         offline)
// --pk X,Y,Z (a bare tool-tip point) and --posek exclude each other.
//
// CSV (`point import`), per robot k, instead of pk_x,pk_y,pk_z:
//   posek_x,posek_y,posek_z   flange/TCP position, mm
//   orientation columns named after the convention's values, lower case:
//     abb     posek_q1,posek_q2,posek_q3,posek_q4   (q1 = w)
//     kuka    posek_a,posek_b,posek_c
//     fanuc   posek_w,posek_p,posek_r
//     yaskawa posek_rx,posek_ry,posek_rz
//     zyz     posek_phi,posek_theta,posek_psi       (degrees)
//   conventionk               the convention of that row (optional when
//                             --conventionk is given for the whole file)
//   toolk_x,toolk_y,toolk_z   optional tool-tip offset, mm, per row (default:
//                             --toolk, else the session's tool offset)
// A file may give robot 1 as a pose and robot 2 as a point or the other way
// round, but not both forms for the same robot. Example:
//   point,pose1_x,pose1_y,pose1_z,pose1_a,pose1_b,pose1_c,convention1,tool1_x,tool1_y,tool1_z,p2_x,p2_y,p2_z
//   1,812.5,-40,630,90,0,180,kuka,0,0,150,1034.1,77.9,-25.5
//
// The flange pose itself is sent to the server as Point.robotk_pose
// (position + quaternion), so it is stored with the point; the tool offset
// and the convention are not part of the stored pose.
#pragma once

#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "client/io/points_csv.h"
#include "core/conventions.h"
#include "core/status.h"

namespace handclasp::cli {

// The pose flags of one robot.
struct RobotPoseFlags {
  std::string pose, convention, tool;
};
// Both robots' pose flags; robot[0] is robot 1.
struct PointPoseFlags {
  RobotPoseFlags robot[2];
};

// Adds --pose1/--convention1/--tool1 and --pose2/--convention2/--tool2.
// `tool_default` ends the --toolk help, e.g. "the session's".
void AddPointPoseOptions(CLI::App* command, PointPoseFlags* flags,
                         const std::string& tool_default = "the session's");
// Adds only --convention1/2 and --tool1/2 (file-wide defaults of an import).
void AddImportPoseOptions(CLI::App* command, PointPoseFlags* flags,
                          const std::string& tool_default = "the session's");

// "1,2,3" -> {1, 2, 3}: comma-separated finite numbers (spaces allowed).
StatusOr<std::vector<double>> ParseNumberList(const std::string& text, const std::string& what);

// A flange pose, its tool offset and the handclasp point they give.
struct PoseTip {
  Pose flange;
  Eigen::Vector3d tool_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d tip_mm = Eigen::Vector3d::Zero();
};

// The handclasp point of robot k (1 or 2) from its flags. `default_tool` is
// used when --toolk is empty. kInvalidArgument (exit 2) on a missing or
// unknown convention, a wrong value count, a non-finite value.
StatusOr<PoseTip> TipFromFlags(const RobotPoseFlags& flags, int robot,
                               const Eigen::Vector3d& default_tool);

// A points file whose rows may give poses (see the header comment). `points`
// holds the computed tool-tip points (as io::PointsFile does for p1_*/p2_*);
// pose[k][row] the flange pose of robot k+1 when that row gave one.
struct PosePointsFile : io::PointsFile {
  std::array<std::vector<std::optional<Pose>>, 2> pose;
  bool has_pose[2] = {false, false};  // robot k+1 is given by pose columns
};

// Parses CSV text. `defaults` gives --conventionk / --toolk; `session_tool`
// the session's offsets (used when neither a toolk column nor --toolk is
// given). Errors are kInvalidArgument naming the file, line and column.
StatusOr<PosePointsFile> ParsePosePointsCsv(const std::string& text, const std::string& source,
                                            const PointPoseFlags& defaults,
                                            const Eigen::Vector3d session_tool[2]);
// ParsePosePointsCsv when the header names pose columns, else the plain
// points reader (io::ParsePointsCsv) with no poses.
StatusOr<PosePointsFile> ParsePointsOrPosesCsv(const std::string& text, const std::string& source,
                                               const PointPoseFlags& defaults,
                                               const Eigen::Vector3d session_tool[2]);
// True when the CSV header names any posek_* column (then the session's tool
// offsets may be needed).
bool CsvHasPoseColumns(const std::string& text);

}  // namespace handclasp::cli
