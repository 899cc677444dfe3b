#include "client/cli/robot_formats.h"

#include <charconv>
#include <cmath>
#include <string>
#include <vector>

#include "core/rotation.h"

namespace handclasp::cli {
namespace {

constexpr size_t kMaxFrameNameLength = 128;
// Below this |cos(pitch)| the roll and yaw axes coincide (gimbal lock).
constexpr double kGimbalLockCos = 1e-12;

std::string Direction(const FrameTransform& t) {
  return "parent_T_child: maps " + t.child_frame + " coordinates into " + t.parent_frame +
         " (p_parent = R p_child + t), i.e. the pose of " + t.child_frame + " in " + t.parent_frame;
}

}  // namespace

std::optional<RobotFormat> ParseRobotFormat(std::string_view name) {
  if (name == "ros2") return RobotFormat::kRos2;
  if (name == "urdf") return RobotFormat::kUrdf;
  if (name == "yaml") return RobotFormat::kYaml;
  return std::nullopt;
}

std::string_view RobotFormatName(RobotFormat format) {
  switch (format) {
    case RobotFormat::kRos2:
      return "ros2";
    case RobotFormat::kUrdf:
      return "urdf";
    case RobotFormat::kYaml:
      return "yaml";
  }
  return "";
}

Status CheckFrameName(const std::string& name, const std::string& flag) {
  if (name.empty() || name.size() > kMaxFrameNameLength) {
    return InvalidArgumentError(flag + ": a frame name has 1 to " +
                                std::to_string(kMaxFrameNameLength) + " characters");
  }
  if (name[0] == '-') return InvalidArgumentError(flag + ": a frame name cannot start with '-'");
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == '/' || c == '-';
    if (!ok) {
      return InvalidArgumentError(flag + ": '" + name.substr(0, 32) +
                                  "' has a character a tf2/URDF frame name cannot have; use "
                                  "letters, digits, '_', '.', '/' and '-'");
    }
  }
  return OkStatus();
}

Eigen::Vector3d UrdfRpyFromMatrix(const Eigen::Matrix3d& r) {
  // R = Rz(y) Ry(p) Rx(r): r31 = -sin p, r32 = cos p sin r, r33 = cos p cos r,
  // r21 = sin y cos p, r11 = cos y cos p.
  const double cos_pitch = std::hypot(r(0, 0), r(1, 0));
  const double pitch = std::atan2(-r(2, 0), cos_pitch);
  if (cos_pitch < kGimbalLockCos) {
    // pitch = +-90 deg and yaw = 0: R = Ry(+-90) Rx(roll), whose first row is
    // (0, +-sin roll, +-cos roll) and second row (0, cos roll, -sin roll).
    const double roll = std::atan2(-r(1, 2), r(1, 1));
    return Eigen::Vector3d(roll, pitch, 0.0);
  }
  return Eigen::Vector3d(std::atan2(r(2, 1), r(2, 2)), pitch, std::atan2(r(1, 0), r(0, 0)));
}

std::string ShortestDouble(double value) {
  if (value == 0.0) return "0";  // also -0
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof(buf), value);
  return std::string(buf, result.ptr);
}

std::string RenderRobotFormat(RobotFormat format, const FrameTransform& t, nlohmann::json* fields) {
  const Eigen::Vector3d t_m = t.parent_t_child_mm / 1000.0;
  const Eigen::Vector4d q_wxyz = QuaternionWxyzFromMatrix(t.parent_R_child);
  const Eigen::Vector3d rpy = UrdfRpyFromMatrix(t.parent_R_child);
  const std::string x = ShortestDouble(t_m.x()), y = ShortestDouble(t_m.y()),
                    z = ShortestDouble(t_m.z());
  const std::string qx = ShortestDouble(q_wxyz[1]), qy = ShortestDouble(q_wxyz[2]),
                    qz = ShortestDouble(q_wxyz[3]), qw = ShortestDouble(q_wxyz[0]);
  const std::string roll = ShortestDouble(rpy[0]), pitch = ShortestDouble(rpy[1]),
                    yaw = ShortestDouble(rpy[2]);
  const std::string direction = Direction(t);
  std::string text;
  nlohmann::json& json = *fields;
  json = {{"convention", std::string(RobotFormatName(format))},
          {"parent_frame", t.parent_frame},
          {"child_frame", t.child_frame},
          {"direction", direction},
          {"translation_m", {t_m.x(), t_m.y(), t_m.z()}},
          {"quaternion_xyzw", {q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]}},
          {"rpy_rad", {rpy[0], rpy[1], rpy[2]}}};
  switch (format) {
    case RobotFormat::kRos2: {
      text = "ros2 run tf2_ros static_transform_publisher --x " + x + " --y " + y + " --z " + z +
             " --qx " + qx + " --qy " + qy + " --qz " + qz + " --qw " + qw + " --frame-id " +
             t.parent_frame + " --child-frame-id " + t.child_frame;
      json["command"] = text;
      text = "# " + t.source + "; " + direction + "; metres, unit quaternion\n" + text + "\n";
      break;
    }
    case RobotFormat::kUrdf: {
      const std::string joint_name = t.parent_frame + "_to_" + t.child_frame;
      std::string xml = "<joint name=\"" + joint_name + "\" type=\"fixed\">\n  <parent link=\"" +
                        t.parent_frame + "\"/>\n  <child link=\"" + t.child_frame +
                        "\"/>\n  <origin xyz=\"" + x + " " + y + " " + z + "\" rpy=\"" + roll +
                        " " + pitch + " " + yaw + "\"/>\n</joint>\n";
      json["joint"] = xml;
      text = "<!-- " + t.source + "; " + direction +
             "; xyz in metres, rpy in radians, fixed axes: R = Rz(yaw) Ry(pitch) Rx(roll) "
             "-->\n" +
             xml;
      break;
    }
    case RobotFormat::kYaml: {
      std::string m;
      for (int i = 0; i < 9; ++i) {
        m += (i > 0 ? ", " : "") + ShortestDouble(t.parent_R_child(i / 3, i % 3));
      }
      std::string yaml = "# " + t.source + "\n";
      yaml += "parent_frame: " + t.parent_frame + "\n";
      yaml += "child_frame: " + t.child_frame + "\n";
      yaml += "transform: parent_T_child  # " + direction + "\n";
      yaml += "translation_m: {x: " + x + ", y: " + y + ", z: " + z + "}\n";
      yaml += "rotation_quaternion: {x: " + qx + ", y: " + qy + ", z: " + qz + ", w: " + qw + "}\n";
      yaml += "rotation_rpy_rad: {roll: " + roll + ", pitch: " + pitch + ", yaw: " + yaw +
              "}  # R = Rz(yaw) Ry(pitch) Rx(roll)\n";
      yaml += "rotation_matrix_row_major: [" + m + "]\n";
      json["yaml"] = yaml;
      text = yaml;
      break;
    }
  }
  return text;
}

}  // namespace handclasp::cli
