#include "client/cli/field_commands.h"

#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>

#include "client/cli/point_pose_input.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/cli/text_format.h"

namespace handclasp::cli {
namespace {

// The session's tool offsets (robot 1, robot 2); exit status on failure.
int SessionTools(const std::string& session_name, const GlobalOptions& global,
                 Eigen::Vector3d tools[2]) {
  client::Client client(Connection(global));
  auto session = client.GetSession(session_name);
  if (!session.ok()) {
    return ReportServiceError("session get " + session_name + " (for its tool offsets)",
                              session.status(), global);
  }
  tools[0] = FromVector3(session->robot1_tool_offset_mm());
  tools[1] = FromVector3(session->robot2_tool_offset_mm());
  return kExitOk;
}

nlohmann::json VectorJson(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

std::string VectorText(const Eigen::Vector3d& v) {
  return Fixed(v.x(), 3) + ", " + Fixed(v.y(), 3) + ", " + Fixed(v.z(), 3);
}

// --convention1/2 and --tool1/2 of `point import`, checked before the file.
bool CheckImportDefaults(const PointPoseFlags& defaults) {
  for (int k = 0; k < 2; ++k) {
    const std::string n = std::to_string(k + 1);
    const RobotPoseFlags& r = defaults.robot[k];
    if (!r.convention.empty() && !ParseConvention(r.convention).ok()) {
      PrintError("--convention" + n + " " + r.convention +
                 ": unknown pose convention (use abb, kuka, fanuc, yaskawa or zyz)");
      return false;
    }
    if (!r.tool.empty()) {
      auto tool = ParseNumberList(r.tool, "--tool" + n);
      if (!tool.ok() || tool->size() != 3) {
        PrintError("--tool" + n + " \"" + r.tool + "\": expected DX,DY,DZ in mm");
        return false;
      }
    }
  }
  return true;
}

struct ConvertFlags {
  std::string p1, p2;
  PointPoseFlags poses;
};

int RunPointConvert(const ConvertFlags& f, const GlobalOptions& global) {
  nlohmann::json json = nlohmann::json::object();
  std::vector<std::vector<std::string>> rows;
  bool any = false;
  for (int k = 0; k < 2; ++k) {
    const RobotPoseFlags& r = f.poses.robot[k];
    const std::string n = std::to_string(k + 1);
    if (r.pose.empty()) {
      if (!r.convention.empty() || !r.tool.empty()) {
        PrintError("--convention" + n + " and --tool" + n + " need --pose" + n);
        return kExitInvalidArgument;
      }
      continue;
    }
    auto tip = TipFromFlags(r, k + 1, Eigen::Vector3d::Zero());
    if (!tip.ok()) {
      PrintError(tip.status().message());
      return kExitInvalidArgument;
    }
    v1::Pose proto_pose;
    SetPose(tip->flange, &proto_pose);
    const auto& q = proto_pose.orientation_wxyz();
    json["p" + n + "_mm"] = VectorJson(tip->tip_mm);
    json["robot" + n] = {{"convention", r.convention},
                         {"position_mm", VectorJson(tip->flange.position_mm)},
                         {"orientation_wxyz", {q.w(), q.x(), q.y(), q.z()}},
                         {"tool_mm", VectorJson(tip->tool_mm)},
                         {"tip_mm", VectorJson(tip->tip_mm)}};
    rows.push_back({"robot " + n, VectorText(tip->flange.position_mm), VectorText(tip->tool_mm),
                    VectorText(tip->tip_mm)});
    any = true;
  }
  if (!any) {
    PrintError("point convert needs --pose1 (with --convention1) and/or --pose2");
    return kExitInvalidArgument;
  }
  return Emit(global, json,
              FormatTable({"", "flange x, y, z (mm)", "tool (mm)", "handclasp point x, y, z (mm)"},
                          rows, {false, true, true, true}));
}

}  // namespace

void AddPointConvertCommand(CLI::App& point, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<ConvertFlags>();
  CLI::App* convert = NewCommand(
      point, "convert",
      "Offline: the handclasp point (flange position + R * tool) of controller poses, as "
      "`point add --pose1 ...` would send it. No server.");
  AddPointPoseOptions(convert, &f->poses, "0");
  convert->callback([f, &global, &exit_code] { exit_code = RunPointConvert(*f, global); });
}

void AddFieldCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  AddExportCommand(app, global, exit_code);
  AddRecalibrateCommand(app, global, exit_code);
  try {
    AddPointConvertCommand(*app.get_subcommand("point"), global, exit_code);
  } catch (const CLI::OptionNotFound&) {
    // No `point` command (built without the service): no convert either.
  }
}

int FillPointPositions(const std::string& p1, const std::string& p2, const PointPoseFlags& poses,
                       const std::string& session_name, const GlobalOptions& global,
                       v1::Point* point) {
  const std::string* bare[2] = {&p1, &p2};
  bool need_session_tool = false;
  for (int k = 0; k < 2; ++k) {
    const RobotPoseFlags& r = poses.robot[k];
    const std::string n = std::to_string(k + 1);
    if (bare[k]->empty() == r.pose.empty()) {
      PrintError("give robot " + n + "'s position as exactly one of --p" + n + " X,Y,Z and --pose" +
                 n + " (with --convention" + n + ")");
      return kExitInvalidArgument;
    }
    if (r.pose.empty() && (!r.convention.empty() || !r.tool.empty())) {
      PrintError("--convention" + n + " and --tool" + n + " need --pose" + n);
      return kExitInvalidArgument;
    }
    if (!r.pose.empty() && r.tool.empty()) need_session_tool = true;
  }
  // Check every flag before asking the server for the tool offsets.
  for (int k = 0; k < 2; ++k) {
    const std::string n = std::to_string(k + 1);
    v1::Vector3* out = k == 0 ? point->mutable_b1_p_mm() : point->mutable_b2_p_mm();
    if (!bare[k]->empty()) {
      auto xyz = ParseNumberList(*bare[k], "--p" + n);
      if (!xyz.ok() || xyz->size() != 3) {
        PrintError("--p" + n + " \"" + *bare[k] +
                   "\": expected X,Y,Z in mm (three finite numbers, e.g. 812.5,-40,630)");
        return kExitInvalidArgument;
      }
      SetVector3({(*xyz)[0], (*xyz)[1], (*xyz)[2]}, out);
    } else if (auto tip = TipFromFlags(poses.robot[k], k + 1, Eigen::Vector3d::Zero()); !tip.ok()) {
      PrintError(tip.status().message());
      return kExitInvalidArgument;
    }
  }
  Eigen::Vector3d tools[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  if (need_session_tool) {
    if (int code = SessionTools(session_name, global, tools); code != kExitOk) return code;
  }
  for (int k = 0; k < 2; ++k) {
    if (poses.robot[k].pose.empty()) continue;
    auto tip = TipFromFlags(poses.robot[k], k + 1, tools[k]);
    if (!tip.ok()) {
      PrintError(tip.status().message());
      return kExitInvalidArgument;
    }
    SetVector3(tip->tip_mm, k == 0 ? point->mutable_b1_p_mm() : point->mutable_b2_p_mm());
    SetPose(tip->flange, k == 0 ? point->mutable_robot1_pose() : point->mutable_robot2_pose());
  }
  return kExitOk;
}

int LoadImportFile(const std::string& path, const PointPoseFlags& defaults,
                   const std::string& session_name, const GlobalOptions& global,
                   PosePointsFile* out) {
  if (!CheckImportDefaults(defaults)) return kExitInvalidArgument;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    PrintError("cannot open " + path);
    return kExitInvalidArgument;
  }
  std::ostringstream text;
  text << in.rdbuf();
  Eigen::Vector3d tools[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  // The session's offsets are the default of pose rows only (bare points need none).
  if (CsvHasPoseColumns(text.str()) &&
      (defaults.robot[0].tool.empty() || defaults.robot[1].tool.empty())) {
    if (int code = SessionTools(session_name, global, tools); code != kExitOk) return code;
  }
  auto file = ParsePointsOrPosesCsv(text.str(), path, defaults, tools);
  if (!file.ok()) {
    PrintError(file.status().message());
    return ExitCodeFor(file.status().code());
  }
  *out = std::move(*file);
  return kExitOk;
}

std::string PoseHashText(const PosePointsFile& file) {
  std::string text;
  for (int k = 0; k < 2; ++k) {
    for (size_t row = 0; row < file.pose[k].size(); ++row) {
      if (!file.pose[k][row]) continue;
      const Pose& p = *file.pose[k][row];
      char line[512];
      std::snprintf(line, sizeof(line),
                    "pose%d %zu %.17g,%.17g,%.17g %.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,"
                    "%.17g\n",
                    k + 1, row, p.position_mm.x(), p.position_mm.y(), p.position_mm.z(),
                    p.rotation(0, 0), p.rotation(0, 1), p.rotation(0, 2), p.rotation(1, 0),
                    p.rotation(1, 1), p.rotation(1, 2), p.rotation(2, 0), p.rotation(2, 1),
                    p.rotation(2, 2));
      text += line;
    }
  }
  return text;
}

void SetImportPoses(const PosePointsFile& file, size_t row, v1::Point* point) {
  if (row < file.pose[0].size() && file.pose[0][row]) {
    SetPose(*file.pose[0][row], point->mutable_robot1_pose());
  }
  if (row < file.pose[1].size() && file.pose[1][row]) {
    SetPose(*file.pose[1][row], point->mutable_robot2_pose());
  }
}

}  // namespace handclasp::cli
