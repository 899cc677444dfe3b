// The calibration in the formats robot software reads (`handclasp export
// --convention ros2|urdf|yaml`), from b1_T_b2 of a stored calibration:
//
//   ros2  the command line of tf2_ros' static_transform_publisher, with
//         --x --y --z in metres, --qx --qy --qz --qw and explicit --frame-id
//         (the parent) and --child-frame-id (the child)
//   urdf  a fixed <joint> whose <origin xyz rpy> is in metres and radians,
//         URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)
//   yaml  a small YAML document with the frames, the direction, the
//         translation (m), the quaternion (x y z w), rpy (rad) and the matrix
//
// The transform is parent_T_child: it maps child coordinates into the
// parent's (p_parent = R p_child + t), i.e. the pose of the child frame in the
// parent frame, which is what tf2 and URDF expect. By default the parent is
// robot 1's base and the child robot 2's base, so parent_T_child = b1_T_b2.
// Numbers are printed in the shortest form that reads back to the same
// double, so nothing is lost on the way.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "core/status.h"

namespace handclasp::cli {

enum class RobotFormat { kRos2, kUrdf, kYaml };

// "ros2" | "urdf" | "yaml", else nullopt (then it may be a controller
// convention, core/conventions.h).
std::optional<RobotFormat> ParseRobotFormat(std::string_view name);
std::string_view RobotFormatName(RobotFormat format);

// A frame name for tf2 / URDF: 1..128 characters of [A-Za-z0-9_./-], not
// starting with '-' (it goes into a command line and an XML attribute
// unquoted). kInvalidArgument naming `flag` otherwise.
Status CheckFrameName(const std::string& name, const std::string& flag);

struct FrameTransform {
  Eigen::Matrix3d parent_R_child = Eigen::Matrix3d::Identity();
  Eigen::Vector3d parent_t_child_mm = Eigen::Vector3d::Zero();
  std::string parent_frame = "robot1_base";
  std::string child_frame = "robot2_base";
  std::string source;  // e.g. "cells/c1/calibrations/3 (ACTIVE)", for the comment line
};

// URDF roll, pitch, yaw (rad) of a rotation: R = Rz(yaw) Ry(pitch) Rx(roll),
// pitch in [-pi/2, pi/2]. At pitch = +-pi/2 (gimbal lock) yaw is 0 and roll
// carries the rotation about the remaining axis.
Eigen::Vector3d UrdfRpyFromMatrix(const Eigen::Matrix3d& r);

// The shortest decimal text that reads back to exactly `value`.
std::string ShortestDouble(double value);

// What the table format prints; `fields` gets the same as JSON fields
// (--format json).
std::string RenderRobotFormat(RobotFormat format, const FrameTransform& transform,
                              nlohmann::json* fields);

}  // namespace handclasp::cli
