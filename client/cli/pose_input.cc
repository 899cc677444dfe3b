#include "client/cli/pose_input.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp::cli {
namespace {

Status Invalid(const std::string& message) {
  return InvalidArgument(ErrorKind::kBadOption, message);
}

std::string Trim(const std::string& s) {
  size_t begin = 0, end = s.size();
  while (begin < end && (s[begin] == ' ' || s[begin] == '\t')) ++begin;
  while (end > begin &&
         (s[end - 1] == ' ' || s[end - 1] == '\t' || s[end - 1] == '\r' || s[end - 1] == '\n')) {
    --end;
  }
  return s.substr(begin, end - begin);
}

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> fields;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    fields.push_back(
        Trim(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return fields;
}

// A whole field as a finite double (locale-independent enough for "C").
bool ParseDouble(const std::string& text, double* value) {
  if (text.empty()) return false;
  char* end = nullptr;
  errno = 0;
  *value = std::strtod(text.c_str(), &end);
  return end != text.c_str() && *end == '\0' && errno != ERANGE && std::isfinite(*value);
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

const char* const kAxes[3] = {"x", "y", "z"};

// A tool offset longer than any cell is a unit mistake, as a position beyond
// that is (PoseFromController refuses those), and position + R * tool could
// overflow to Inf.
bool ToolInRange(const Eigen::Vector3d& tool_mm) {
  return tool_mm.cwiseAbs().maxCoeff() <= tol::kMaxAbsCoordinate_mm;
}
const char* const kToolRange = "beyond the 100 m limit (offsets are millimetres)";

}  // namespace

void AddPointPoseOptions(CLI::App* command, PointPoseFlags* flags,
                         const std::string& tool_default) {
  for (int k = 0; k < 2; ++k) {
    const std::string n = std::to_string(k + 1);
    command->add_option("--pose" + n, flags->robot[k].pose,
                        "instead of --p" + n + ": robot " + n +
                            "'s flange/TCP pose as its controller lists it, X,Y,Z mm then the "
                            "angles in deg (abb: X,Y,Z,q1,q2,q3,q4)");
    command->add_option("--convention" + n, flags->robot[k].convention,
                        "convention of --pose" + n + ": abb|kuka|fanuc|yaskawa|zyz");
    command->add_option("--tool" + n, flags->robot[k].tool,
                        "tool-tip offset of robot " + n +
                            " in its flange frame, DX,DY,DZ mm (default: " + tool_default + ")");
  }
}

void AddImportPoseOptions(CLI::App* command, PointPoseFlags* flags,
                          const std::string& tool_default) {
  for (int k = 0; k < 2; ++k) {
    const std::string n = std::to_string(k + 1);
    command->add_option("--convention" + n, flags->robot[k].convention,
                        "convention of the pose" + n +
                            "_* columns when the file has no "
                            "convention" +
                            n + " column: abb|kuka|fanuc|yaskawa|zyz");
    command->add_option("--tool" + n, flags->robot[k].tool,
                        "robot " + n + " tool-tip offset DX,DY,DZ mm when the file has no tool" +
                            n + "_* columns (default: " + tool_default + ")");
  }
}

StatusOr<std::vector<double>> ParseNumberList(const std::string& text, const std::string& what) {
  std::vector<double> values;
  for (const std::string& part : Split(text)) {
    double value = 0;
    if (!ParseDouble(part, &value)) {
      return Invalid(what + " \"" + text + "\": \"" + part + "\" is not a finite number");
    }
    values.push_back(value);
  }
  return values;
}

StatusOr<PoseTip> TipFromFlags(const RobotPoseFlags& flags, int robot,
                               const Eigen::Vector3d& default_tool) {
  const std::string n = std::to_string(robot);
  if (flags.convention.empty()) {
    return Invalid("--pose" + n + " needs --convention" + n + " abb|kuka|fanuc|yaskawa|zyz");
  }
  auto convention = ParseConvention(flags.convention);
  if (!convention.ok()) return Invalid("--convention" + n + ": " + convention.status().message());
  auto values = ParseNumberList(flags.pose, "--pose" + n);
  if (!values.ok()) return values.status();
  auto flange = PoseFromController(*convention, *values);
  if (!flange.ok()) {
    std::string names;
    for (const auto& name : ConventionValueNames(*convention)) {
      names += (names.empty() ? "" : ",") + name;
    }
    return Invalid("--pose" + n + " \"" + flags.pose + "\": " + flange.status().message() + " (" +
                   std::string(ConventionName(*convention)) + ": " + names + ")");
  }
  PoseTip out;
  out.flange = *flange;
  out.tool_mm = default_tool;
  if (!flags.tool.empty()) {
    auto tool = ParseNumberList(flags.tool, "--tool" + n);
    if (!tool.ok()) return tool.status();
    if (tool->size() != 3) {
      return Invalid("--tool" + n + " \"" + flags.tool + "\": expected DX,DY,DZ in mm, got " +
                     std::to_string(tool->size()) + " values");
    }
    out.tool_mm = Eigen::Vector3d((*tool)[0], (*tool)[1], (*tool)[2]);
    if (!ToolInRange(out.tool_mm)) {
      return Invalid("--tool" + n + " \"" + flags.tool + "\": " + kToolRange);
    }
  }
  out.tip_mm = TipPoint(out.flange, out.tool_mm);
  return out;
}

bool CsvHasPoseColumns(const std::string& text) {
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    for (const auto& column : Split(t)) {
      if (column.rfind("pose1_", 0) == 0 || column.rfind("pose2_", 0) == 0) return true;
    }
    return false;
  }
  return false;
}

StatusOr<PosePointsFile> ParsePointsOrPosesCsv(const std::string& text, const std::string& source,
                                               const PointPoseFlags& defaults,
                                               const Eigen::Vector3d session_tool[2]) {
  if (CsvHasPoseColumns(text)) return ParsePosePointsCsv(text, source, defaults, session_tool);
  auto plain = io::ParsePointsCsv(text, source);
  if (!plain.ok()) return plain.status();
  PosePointsFile file;
  static_cast<io::PointsFile&>(file) = std::move(*plain);
  file.pose[0].assign(file.points.size(), std::nullopt);
  file.pose[1].assign(file.points.size(), std::nullopt);
  return file;
}

StatusOr<PosePointsFile> ParsePosePointsCsv(const std::string& text, const std::string& source,
                                            const PointPoseFlags& defaults,
                                            const Eigen::Vector3d session_tool[2]) {
  PosePointsFile file;
  file.source = source;
  std::istringstream in(text);
  std::string line;
  int line_number = 0;
  // Per robot: column indexes of pk_x..z, or of the pose columns.
  std::optional<size_t> point_col[2][3];  // value-initialised: no column yet
  auto where = [&](int at) { return source + ":" + std::to_string(at); };
  auto column = [&](const std::string& name) { return file.ColumnIndex(name); };

  while (std::getline(in, line)) {
    ++line_number;
    if (line_number == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    std::vector<std::string> fields = Split(trimmed);
    if (file.header_line == 0) {
      file.header_line = line_number;
      file.header = fields;
      for (int k = 0; k < 2; ++k) {
        const std::string n = std::to_string(k + 1);
        int points_found = 0;
        for (int a = 0; a < 3; ++a) {
          point_col[k][a] = column("p" + n + "_" + kAxes[a]);
          if (point_col[k][a]) ++points_found;
        }
        bool pose_found = false;
        for (const auto& name : file.header) {
          if (name.rfind("pose" + n + "_", 0) == 0) pose_found = true;
        }
        if (points_found > 0 && pose_found) {
          return Invalid(where(line_number) + ": header gives robot " + n + " both as p" + n +
                         "_* and as pose" + n + "_* columns; keep one");
        }
        if (pose_found) {
          file.has_pose[k] = true;
          for (const char* axis : kAxes) {
            if (!column("pose" + n + "_" + axis)) {
              return Invalid(where(line_number) + ": header lacks column pose" + n + "_" + axis);
            }
          }
        } else if (points_found < 3) {
          return Invalid(where(line_number) + ": header lacks robot " + n + "'s columns: p" + n +
                         "_x,p" + n + "_y,p" + n + "_z or pose" + n + "_x,... (a pose)");
        }
      }
      continue;
    }
    if (fields.size() != file.header.size()) {
      return Invalid(where(line_number) + ": expected " + std::to_string(file.header.size()) +
                     " fields (as the header on line " + std::to_string(file.header_line) +
                     "), found " + std::to_string(fields.size()));
    }
    auto number = [&](const std::string& name, double* value) -> Status {
      const auto index = column(name);
      if (!index) return Invalid(where(line_number) + ": header lacks column " + name);
      if (!ParseDouble(fields[*index], value)) {
        return Invalid(where(line_number) + ": field " + name + ": \"" + fields[*index] +
                       "\" is not a finite number");
      }
      return Status::Ok();
    };
    PointPair pair;
    std::optional<Pose> poses[2];
    for (int k = 0; k < 2; ++k) {
      const std::string n = std::to_string(k + 1);
      Eigen::Vector3d& tip = k == 0 ? pair.b1_p_mm : pair.b2_p_mm;
      if (!file.has_pose[k]) {
        for (int a = 0; a < 3; ++a) {
          if (auto s = number("p" + n + "_" + kAxes[a], &tip[a]); !s.ok()) return s;
        }
        continue;
      }
      std::string convention_name = defaults.robot[k].convention;
      if (const auto index = column("convention" + n); index && !fields[*index].empty()) {
        convention_name = Lower(fields[*index]);
      }
      if (convention_name.empty()) {
        return Invalid(where(line_number) + ": no convention for robot " + n +
                       "'s pose: add a convention" + n + " column or --convention" + n);
      }
      auto convention = ParseConvention(convention_name);
      if (!convention.ok()) {
        return Invalid(where(line_number) + ": convention" + n + ": " +
                       convention.status().message());
      }
      const auto names = ConventionValueNames(*convention);
      std::vector<double> values(names.size());
      for (size_t i = 0; i < names.size(); ++i) {
        if (auto s = number("pose" + n + "_" + Lower(names[i]), &values[i]); !s.ok()) return s;
      }
      auto flange = PoseFromController(*convention, values);
      if (!flange.ok()) {
        return Invalid(where(line_number) + ": robot " + n + " pose: " + flange.status().message());
      }
      Eigen::Vector3d tool = session_tool[k];
      if (!defaults.robot[k].tool.empty()) {
        auto list = ParseNumberList(defaults.robot[k].tool, "--tool" + n);
        if (!list.ok()) return list.status();
        if (list->size() != 3) return Invalid("--tool" + n + ": expected DX,DY,DZ in mm");
        tool = Eigen::Vector3d((*list)[0], (*list)[1], (*list)[2]);
        if (!ToolInRange(tool)) return Invalid("--tool" + n + ": " + kToolRange);
      }
      int tool_columns = 0;
      for (const char* axis : kAxes) tool_columns += column("tool" + n + "_" + axis) ? 1 : 0;
      if (tool_columns != 0 && tool_columns != 3) {
        return Invalid(where(file.header_line) + ": give all of tool" + n + "_x,tool" + n +
                       "_y,tool" + n + "_z or none");
      }
      if (tool_columns == 3) {
        for (int a = 0; a < 3; ++a) {
          if (auto s = number("tool" + n + "_" + kAxes[a], &tool[a]); !s.ok()) return s;
        }
        if (!ToolInRange(tool)) {
          return Invalid(where(line_number) + ": tool" + n + "_x,_y,_z: " + kToolRange);
        }
      }
      tip = TipPoint(*flange, tool);
      poses[k] = *flange;
    }
    file.points.push_back(pair);
    file.lines.push_back(line_number);
    file.fields.push_back(fields);
    file.pose[0].push_back(poses[0]);
    file.pose[1].push_back(poses[1]);
  }
  if (file.header_line == 0) {
    return Invalid(source + ": no header row (the file is empty or only comments)");
  }
  if (file.points.empty()) {
    return Invalid(source + ": no data rows after the header on line " +
                   std::to_string(file.header_line));
  }
  return file;
}

}  // namespace handclasp::cli
