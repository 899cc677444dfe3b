// `handclasp export`: the base frame of robot 2 in robot 1's frame (b1_T_b2
// of a stored calibration) in a controller's convention, in the order and
// units of its base-frame screen, so that it can be keyed in; or in a format
// robot software reads (ros2, urdf, yaml: robot_formats.h).
#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/cli/field_commands.h"
#include "client/cli/robot_formats.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/cli/text_format.h"
#include "core/conventions.h"

namespace handclasp::cli {
namespace {

struct ExportFlags {
  std::string cell, convention;
  std::string parent_frame = "robot1_base", child_frame = "robot2_base";
  int64_t version = 0;
  bool active = false;
  int tool = 0;  // --tool K: robot K's estimated tool offset instead of the base frame
  CLI::Option* version_option = nullptr;
};

// Where the values go on the controller, in words.
std::string ScreenName(Convention c) {
  switch (c) {
    case Convention::kAbb:
      return "ABB work object / base frame: x y z (mm), q1 q2 q3 q4";
    case Convention::kKuka:
      return "KUKA BASE data: X Y Z (mm), A B C (deg)";
    case Convention::kFanuc:
      return "FANUC user frame: X Y Z (mm), W P R (deg)";
    case Convention::kYaskawa:
      return "Yaskawa user frame: X Y Z (mm), Rx Ry Rz (deg)";
    case Convention::kZyz:
      return "ZYZ Euler (paper): X Y Z (mm), phi theta psi (deg)";
  }
  return "";
}

// Where a tool offset goes on the controller. A handclasp is a point, so only
// the tool centre point's position is estimated; the tool frame's orientation
// stays what the controller has.
std::string ToolScreenName(Convention c) {
  switch (c) {
    case Convention::kAbb:
      return "ABB tooldata tframe.trans: x y z (mm); keep tframe.rot";
    case Convention::kKuka:
      return "KUKA TOOL_DATA: X Y Z (mm); keep A B C";
    case Convention::kFanuc:
      return "FANUC UTOOL (tool frame): X Y Z (mm); keep W P R";
    case Convention::kYaskawa:
      return "Yaskawa tool file: X Y Z (mm); keep Rx Ry Rz";
    case Convention::kZyz:
      return "tool centre point in the flange frame: X Y Z (mm)";
  }
  return "";
}

// `export --tool K`: robot K's tool offset estimated with the calibration.
int EmitToolOffset(const v1::Calibration& calibration, int robot, Convention convention,
                   const GlobalOptions& global) {
  const v1::ToolOffsetEstimate* tool = nullptr;
  for (const auto& t : calibration.tool_offsets()) {
    if (t.robot() == robot) tool = &t;
  }
  const std::string k = std::to_string(robot);
  if (tool == nullptr) {
    PrintError(calibration.name() + " has no estimated tool " + k +
               " offset: solve with --estimate-tools " + k + " (flange poses needed)");
    return kExitFailedPrecondition;
  }
  const double values[3] = {tool->offset_mm().x(), tool->offset_mm().y(), tool->offset_mm().z()};
  const double nominal[3] = {tool->nominal_mm().x(), tool->nominal_mm().y(),
                             tool->nominal_mm().z()};
  const std::vector<std::string> all_names = ConventionValueNames(convention);
  const std::vector<std::string> names(all_names.begin(), all_names.begin() + 3);
  nlohmann::json json = {
      {"convention", std::string(ConventionName(convention))},
      {"robot", robot},
      {"names", names},
      {"values", {values[0], values[1], values[2]}},
      {"nominal", {nominal[0], nominal[1], nominal[2]}},
      {"ci95_mm", std::vector<double>(tool->ci95_mm().begin(), tool->ci95_mm().end())},
      {"orientation", "unchanged: only the tool centre point is estimated"},
      {"version", calibration.version()},
      {"name", calibration.name()},
      {"state", StateName(calibration.state())}};
  std::vector<std::vector<std::string>> rows;
  for (int i = 0; i < 3; ++i) {
    const double ci = i < tool->ci95_mm_size() ? tool->ci95_mm(i) : 0.0;
    rows.push_back(
        {names[i], Fixed(values[i], 3), "mm", Fixed(values[i] - nominal[i], 3), Fixed(ci, 3)});
  }
  const std::string table = calibration.name() + " (" + StateName(calibration.state()) +
                            "): robot " + k +
                            "'s tool centre point, estimated with the base frame\n" +
                            ToolScreenName(convention) + "\n\n" +
                            FormatTable({"field", "value", "unit", "change", "95% +-"}, rows,
                                        {false, true, false, true, true});
  return Emit(global, json, table);
}

int RunExport(const ExportFlags& f, const GlobalOptions& global) {
  const bool by_version = f.version_option->count() > 0;
  if (by_version == f.active) {
    PrintError("export needs exactly one of --version N and --active");
    return kExitInvalidArgument;
  }
  const std::optional<RobotFormat> robot_format = ParseRobotFormat(f.convention);
  auto convention = ParseConvention(robot_format ? "abb" : f.convention);
  if (!convention.ok()) {
    PrintError("--convention: " + convention.status().message() +
               " (or one of the robot-software formats ros2, urdf, yaml)");
    return kExitInvalidArgument;
  }
  for (const Status& s : {CheckFrameName(f.parent_frame, "--parent-frame"),
                          CheckFrameName(f.child_frame, "--child-frame")}) {
    if (!s.ok()) {
      PrintError(s.message());
      return kExitInvalidArgument;
    }
  }
  if (f.tool != 0 && f.tool != 1 && f.tool != 2) {
    PrintError("--tool " + std::to_string(f.tool) +
               ": the robot whose tool offset to print, 1 or 2");
    return kExitInvalidArgument;
  }
  if (f.tool != 0 && robot_format) {
    PrintError(
        "--tool prints a controller's tool data: use --convention abb, kuka, fanuc, "
        "yaskawa or zyz with it");
    return kExitInvalidArgument;
  }
  const std::string name =
      CalibrationName(f.cell, by_version ? std::to_string(f.version) : "active");
  client::Client client(Connection(global));
  auto calibration = client.GetCalibration(name);
  if (!calibration.ok()) return ReportServiceError("export " + name, calibration.status(), global);
  if (f.tool != 0) return EmitToolOffset(*calibration, f.tool, *convention, global);
  const auto& m = calibration->b1_r_b2().matrix_row_major();
  if (m.size() != 9) {
    PrintError(calibration->name() + " has no rotation matrix (" + std::to_string(m.size()) +
               " entries)");
    return kExitOther;
  }
  Pose pose;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) pose.rotation(i, k) = m[3 * i + k];
  }
  const auto& t = calibration->b1_t_b2_mm();
  pose.position_mm = Eigen::Vector3d(t.x(), t.y(), t.z());
  if (robot_format) {
    FrameTransform transform;
    transform.parent_R_child = pose.rotation;
    transform.parent_t_child_mm = pose.position_mm;
    transform.parent_frame = f.parent_frame;
    transform.child_frame = f.child_frame;
    transform.source = calibration->name() + " (" + StateName(calibration->state()) +
                       "), b1_T_b2: robot 2's base in robot 1's base";
    nlohmann::json fields;
    const std::string text = RenderRobotFormat(*robot_format, transform, &fields);
    fields["version"] = calibration->version();
    fields["name"] = calibration->name();
    fields["state"] = StateName(calibration->state());
    return Emit(global, fields, text);
  }
  const std::vector<double> values = ControllerFromPose(*convention, pose);
  const std::vector<std::string> names = ConventionValueNames(*convention);

  nlohmann::json json = {{"convention", std::string(ConventionName(*convention))},
                         {"values", values},
                         {"names", names},
                         {"version", calibration->version()},
                         {"name", calibration->name()},
                         {"state", StateName(calibration->state())},
                         {"frame", "robot 2 base in robot 1 base (b1_T_b2)"}};
  std::vector<std::vector<std::string>> rows;
  for (size_t i = 0; i < values.size(); ++i) {
    // mm to 3 decimals, degrees to 4, quaternion components to 6.
    const int decimals = i < 3 ? 3 : (*convention == Convention::kAbb ? 6 : 4);
    const std::string unit = i < 3 ? "mm" : (*convention == Convention::kAbb ? "" : "deg");
    rows.push_back({names[i], Fixed(values[i], decimals), unit});
  }
  const std::string table = calibration->name() + " (" + StateName(calibration->state()) +
                            "): robot 2's base frame in robot 1's frame\n" +
                            ScreenName(*convention) + "\n\n" +
                            FormatTable({"field", "value", "unit"}, rows, {false, true, false});
  return Emit(global, json, table);
}

}  // namespace

void AddExportCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<ExportFlags>();
  CLI::App* command = NewCommand(
      app, "export",
      "Print robot 2's base frame in robot 1's frame (a stored calibration) in a controller's "
      "convention, in the order and units of its base-frame screen, to key it in.");
  command->add_option("--cell", f->cell, "cell id")->required();
  f->version_option = command->add_option("--version", f->version, "version number 1, 2, ...");
  command->add_flag("--active", f->active, "the active calibration");
  command->add_option("--tool", f->tool,
                      "print robot 1's or 2's tool centre point estimated with the calibration "
                      "(solve --estimate-tools) as the controller's tool data, instead of the "
                      "base frame");
  command
      ->add_option("--convention", f->convention,
                   "abb (x y z q1..q4), kuka (X Y Z A B C), fanuc (X Y Z W P R), "
                   "yaskawa (X Y Z Rx Ry Rz), zyz (X Y Z phi theta psi); or for robot software: "
                   "ros2 (static_transform_publisher command line), urdf (fixed <joint>), yaml")
      ->required();
  command
      ->add_option("--parent-frame", f->parent_frame,
                   "ros2/urdf/yaml: the parent frame's name (robot 1's base)")
      ->capture_default_str();
  command
      ->add_option("--child-frame", f->child_frame,
                   "ros2/urdf/yaml: the child frame's name (robot 2's base)")
      ->capture_default_str();
  command->callback([f, &global, &exit_code] { exit_code = RunExport(*f, global); });
}

}  // namespace handclasp::cli
