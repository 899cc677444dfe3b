// Fuzz target: controller poses, from the text the CLI reads
// (client/cli/pose_input.h) down to the conventions of core/conventions.h.
//
// Input: the first byte picks the mode (one of the letters below, or any other
// byte modulo 3), the rest is the mode's payload:
//   'p'  three lines: --pose1 text, --convention1 text, --tool1 text.
//        ParseNumberList and TipFromFlags; the parsed numbers then go through
//        PoseFromController of every convention.
//   'c'  a first line "conv1;tool1;conv2;tool2" (the --conventionK/--toolK
//        defaults), then the text of a points file: ParsePosePointsCsv and
//        CsvHasPoseColumns.
//   'b'  one byte (convention, modulo 5), then 7 pose values and 3 tool
//        values as raw little-endian doubles (missing bytes read as zero),
//        so NaN, Inf, subnormals and 1e308 arrive bit-exact.
// Every pose a parser accepts is checked: rotation orthonormal with det +1,
// position as given, ControllerFromPose in its documented ranges and reading
// back as the same rotation (and, away from the singularities, as the same
// angles), the tool tip as far from the flange as the tool is long.
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "client/cli/pose_input.h"
#include "client/cli/pose_proto.h"
#include "core/conventions.h"
#include "core/rotation.h"
#include "core/tolerances.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using handclasp::Convention;
using handclasp::Pose;
using handclasp::StatusCode;

constexpr Convention kConventions[5] = {Convention::kAbb, Convention::kKuka, Convention::kFanuc,
                                        Convention::kYaskawa, Convention::kZyz};

// Round trips are exact up to rounding; 1e-9 rad is ~1e-6 mm at 1 m, far below
// any controller's display and far above the rounding of these few products.
constexpr double kRotationRoundTrip_rad = 1e-9;
constexpr double kAngleRoundTrip_deg = 1e-8;
// ABB quaternions are refused beyond this norm error (core/conventions.h).
constexpr double kQuaternionNormTolerance = 1e-3;
// The angle round trip is checked only this far from the singular
// configurations (B = +-90, theta = 0 or 180) and from the +-180 wrap.
constexpr double kSingularityMargin_deg = 1.0;
constexpr double kWrapMargin_deg = 1e-3;

const char* Name(Convention c) { return handclasp::ConventionName(c).data(); }

double WrapDeg(double deg) { return std::remainder(deg, 360.0); }

void CheckRotation(const Eigen::Matrix3d& r, const char* what) {
  FUZZ_CHECK(handclasp::IsRotation(r), "%s is not a rotation: [%g %g %g; %g %g %g; %g %g %g]", what,
             r(0, 0), r(0, 1), r(0, 2), r(1, 0), r(1, 1), r(1, 2), r(2, 0), r(2, 1), r(2, 2));
}

// The values a controller would show for `pose`, checked against the ranges
// conventions.h documents, and read back.
void CheckControllerRoundTrip(Convention c, const Pose& pose) {
  const std::vector<double> out = handclasp::ControllerFromPose(c, pose);
  FUZZ_CHECK(static_cast<int>(out.size()) == handclasp::ConventionValueCount(c), "%s: %zu values",
             Name(c), out.size());
  for (double v : out) FUZZ_CHECK(std::isfinite(v), "%s: written value %g", Name(c), v);
  for (int i = 0; i < 3; ++i) {
    FUZZ_CHECK(out[i] == pose.position_mm[i], "%s: position %d written as %.17g, is %.17g", Name(c),
               i, out[i], pose.position_mm[i]);
  }
  switch (c) {
    case Convention::kAbb: {
      const Eigen::Vector4d q(out[3], out[4], out[5], out[6]);
      FUZZ_CHECK(q[0] >= 0 && std::abs(q.norm() - 1) < 1e-12, "abb: written q %g %g %g %g", q[0],
                 q[1], q[2], q[3]);
      break;
    }
    case Convention::kKuka:
    case Convention::kFanuc:
    case Convention::kYaskawa:
      for (int i = 3; i < 6; ++i) {
        FUZZ_CHECK(std::abs(out[i]) <= 180, "%s: angle %d written as %g", Name(c), i, out[i]);
      }
      FUZZ_CHECK(std::abs(out[4]) <= 90, "%s: middle angle written as %g", Name(c), out[4]);
      break;
    case Convention::kZyz:
      FUZZ_CHECK(std::abs(out[3]) <= 180 && std::abs(out[5]) <= 180 && out[4] >= 0 && out[4] <= 180,
                 "zyz: written as %g %g %g", out[3], out[4], out[5]);
      break;
  }
  const auto back = handclasp::PoseFromController(c, out);
  FUZZ_CHECK(back.ok(), "%s: written pose does not read back: %s", Name(c),
             back.status().message().c_str());
  const double error = handclasp::GeodesicAngle(back->rotation, pose.rotation);
  FUZZ_CHECK(error <= kRotationRoundTrip_rad,
             "%s: written %.17g,%.17g,%.17g (,%.17g) reads back %.3g rad off", Name(c), out[3],
             out[4], out[5], out.size() > 6 ? out[6] : 0.0, error);
}

// The angles themselves come back when they are in the written range and away
// from the singularity, where the decomposition is unique.
void CheckAngleRoundTrip(Convention c, const std::vector<double>& in) {
  if (c == Convention::kAbb) return;  // quaternions: covered by the rotation check
  const double first = in[3], middle = in[4], last = in[5];
  const bool zyz = c == Convention::kZyz;
  const bool in_range =
      std::abs(first) < 180 - kWrapMargin_deg && std::abs(last) < 180 - kWrapMargin_deg &&
      (zyz ? (middle > kSingularityMargin_deg && middle < 180 - kSingularityMargin_deg)
           : std::abs(middle) < 90 - kSingularityMargin_deg);
  if (!in_range) return;
  const auto pose = handclasp::PoseFromController(c, in);
  const std::vector<double> out = handclasp::ControllerFromPose(c, *pose);
  for (int i = 3; i < 6; ++i) {
    FUZZ_CHECK(std::abs(WrapDeg(out[i] - in[i])) <= kAngleRoundTrip_deg,
               "%s: %.17g,%.17g,%.17g written back as %.17g,%.17g,%.17g", Name(c), in[3], in[4],
               in[5], out[3], out[4], out[5]);
  }
}

void CheckFromController(Convention c, const std::vector<double>& values) {
  const auto pose = handclasp::PoseFromController(c, values);
  const int want = handclasp::ConventionValueCount(c);
  if (static_cast<int>(values.size()) != want) {
    FUZZ_CHECK(!pose.ok(), "%s: accepted %zu values", Name(c), values.size());
    return;
  }
  const bool finite =
      std::all_of(values.begin(), values.end(), [](double v) { return std::isfinite(v); });
  if (!finite) {
    FUZZ_CHECK(!pose.ok(), "%s: accepted a non-finite value", Name(c));
    return;
  }
  const double far_mm = std::max({std::abs(values[0]), std::abs(values[1]), std::abs(values[2])});
  if (far_mm > handclasp::tol::kMaxAbsCoordinate_mm) {
    FUZZ_CHECK(!pose.ok() && pose.status().kind() == handclasp::ErrorKind::kOutOfRange,
               "%s: accepted a position %g mm from the origin", Name(c), far_mm);
    return;
  }
  if (c == Convention::kAbb) {
    const double norm = Eigen::Vector4d(values[3], values[4], values[5], values[6]).norm();
    const bool unit = std::abs(norm - 1) <= kQuaternionNormTolerance;
    FUZZ_CHECK(pose.ok() == unit, "abb: quaternion norm %.17g %s", norm,
               pose.ok() ? "accepted" : "refused");
  }
  if (!pose.ok()) {
    FUZZ_CHECK(pose.status().code() == StatusCode::kInvalidArgument, "%s: code %d", Name(c),
               static_cast<int>(pose.status().code()));
    return;
  }
  CheckRotation(pose->rotation, Name(c));
  for (int i = 0; i < 3; ++i) {
    FUZZ_CHECK(pose->position_mm[i] == values[i], "%s: position %d", Name(c), i);
  }
  if (c == Convention::kAbb) {
    // The rotation keeps its own axis, the quaternion's vector part.
    const Eigen::Vector3d axis(values[4], values[5], values[6]);
    FUZZ_CHECK((pose->rotation * axis - axis).norm() <= 1e-9 * axis.norm(), "abb: axis moved");
  }
  for (Convention to : kConventions) CheckControllerRoundTrip(to, *pose);
  CheckAngleRoundTrip(c, values);

  // What `point add` sends: a unit quaternion with w >= 0 of the same rotation.
  handclasp::v1::Pose proto;
  handclasp::cli::SetPose(*pose, &proto);
  const auto& q = proto.orientation_wxyz();
  const Eigen::Vector4d wxyz(q.w(), q.x(), q.y(), q.z());
  FUZZ_CHECK(wxyz[0] >= 0 && std::abs(wxyz.norm() - 1) < 1e-12, "SetPose: q %g %g %g %g", wxyz[0],
             wxyz[1], wxyz[2], wxyz[3]);
  FUZZ_CHECK(handclasp::GeodesicAngle(handclasp::MatrixFromQuaternionWxyz(wxyz), pose->rotation) <=
                 kRotationRoundTrip_rad,
             "SetPose: quaternion is another rotation");
  // The same pose as the server stores it (a quaternion), and as solves give
  // rotations: every entry now carries rounding, not only the products above.
  Pose stored = *pose;
  stored.rotation = handclasp::MatrixFromQuaternionWxyz(wxyz);
  for (Convention to : kConventions) CheckControllerRoundTrip(to, stored);
}

// A rotation keeps lengths: the tip is as far from the flange as the tool is long.
void CheckTip(const Pose& flange, const Eigen::Vector3d& tool_mm, const Eigen::Vector3d& tip_mm,
              const char* what) {
  FUZZ_CHECK(tip_mm.allFinite(), "%s: tip %g %g %g from finite input", what, tip_mm.x(), tip_mm.y(),
             tip_mm.z());
  const double length = tool_mm.norm(), distance = (tip_mm - flange.position_mm).norm();
  const double scale = std::max({1.0, length, flange.position_mm.norm()});
  FUZZ_CHECK(std::abs(distance - length) <= 1e-12 * scale,
             "%s: tip %.17g mm from the flange, "
             "tool %.17g mm long",
             what, distance, length);
}

std::vector<std::string> Lines(std::string_view text, size_t count) {
  std::vector<std::string> lines;
  while (lines.size() + 1 < count) {
    const size_t newline = text.find('\n');
    if (newline == std::string_view::npos) break;
    lines.emplace_back(text.substr(0, newline));
    text.remove_prefix(newline + 1);
  }
  lines.emplace_back(text);
  lines.resize(count);
  return lines;
}

std::vector<std::string> SplitOn(const std::string& text, char separator, size_t count) {
  std::vector<std::string> parts;
  size_t start = 0;
  while (parts.size() + 1 < count) {
    const size_t at = text.find(separator, start);
    if (at == std::string::npos) break;
    parts.push_back(text.substr(start, at - start));
    start = at + 1;
  }
  parts.push_back(text.substr(start));
  parts.resize(count);
  return parts;
}

void FuzzFlags(std::string_view payload) {
  const std::vector<std::string> lines = Lines(payload, 3);
  handclasp::cli::RobotPoseFlags flags{lines[0], lines[1], lines[2]};

  const auto values = handclasp::cli::ParseNumberList(flags.pose, "--pose1");
  if (values.ok()) {
    const size_t fields = 1 + std::count(flags.pose.begin(), flags.pose.end(), ',');
    FUZZ_CHECK(values->size() == fields, "%zu numbers from %zu fields", values->size(), fields);
    for (double v : *values) FUZZ_CHECK(std::isfinite(v), "ParseNumberList gave %g", v);
    for (Convention c : kConventions) CheckFromController(c, *values);
  } else {
    FUZZ_CHECK(values.status().code() == StatusCode::kInvalidArgument, "ParseNumberList code");
  }

  const Eigen::Vector3d default_tool(0, 0, 150);
  const auto tip = handclasp::cli::TipFromFlags(flags, 1, default_tool);
  if (!tip.ok()) {
    FUZZ_CHECK(tip.status().code() == StatusCode::kInvalidArgument, "TipFromFlags code");
    return;
  }
  CheckRotation(tip->flange.rotation, "TipFromFlags");
  if (flags.tool.empty()) FUZZ_CHECK(tip->tool_mm == default_tool, "default tool not used");
  CheckTip(tip->flange, tip->tool_mm, tip->tip_mm, "TipFromFlags");
}

void FuzzCsv(std::string_view payload) {
  const std::vector<std::string> lines = Lines(payload, 2);
  const std::vector<std::string> defaults_text = SplitOn(lines[0], ';', 4);
  handclasp::cli::PointPoseFlags defaults;
  for (int k = 0; k < 2; ++k) {
    defaults.robot[k].convention = defaults_text[2 * k];
    defaults.robot[k].tool = defaults_text[2 * k + 1];
  }
  const Eigen::Vector3d session_tool[2] = {Eigen::Vector3d(0, 0, 120), Eigen::Vector3d(10, -5, 80)};
  const std::string& text = lines[1];
  const auto file = handclasp::cli::ParsePosePointsCsv(text, "fuzz.csv", defaults, session_tool);
  if (!file.ok()) {
    FUZZ_CHECK(file.status().code() == StatusCode::kInvalidArgument, "code %d",
               static_cast<int>(file.status().code()));
    FUZZ_CHECK(file.status().message().rfind("fuzz.csv", 0) == 0 ||
                   file.status().message().rfind("--tool", 0) == 0,
               "message names neither the file nor the flag: %s", file.status().message().c_str());
    return;
  }
  const size_t n = file->points.size();
  FUZZ_CHECK(n > 0 && file->lines.size() == n && file->fields.size() == n &&
                 file->pose[0].size() == n && file->pose[1].size() == n,
             "rows %zu, lines %zu, fields %zu, poses %zu %zu", n, file->lines.size(),
             file->fields.size(), file->pose[0].size(), file->pose[1].size());
  if (file->has_pose[0] || file->has_pose[1]) {
    // The CLI asks the server for the session's tool offsets only when this
    // says so.
    FUZZ_CHECK(handclasp::cli::CsvHasPoseColumns(text), "pose file not recognised as one");
  }
  for (size_t row = 0; row < n; ++row) {
    for (int k = 0; k < 2; ++k) {
      const auto& pose = file->pose[k][row];
      FUZZ_CHECK(pose.has_value() == file->has_pose[k], "row %zu robot %d: pose %d, has_pose %d",
                 row, k + 1, pose.has_value(), file->has_pose[k]);
      const Eigen::Vector3d& tip = k == 0 ? file->points[row].b1_p_mm : file->points[row].b2_p_mm;
      FUZZ_CHECK(tip.allFinite(), "row %zu robot %d: tip %g %g %g", row, k + 1, tip.x(), tip.y(),
                 tip.z());
      if (pose) CheckRotation(pose->rotation, "ParsePosePointsCsv");
    }
  }
}

void FuzzBinary(std::string_view payload) {
  if (payload.empty()) return;
  const Convention c = kConventions[static_cast<uint8_t>(payload[0]) % 5];
  payload.remove_prefix(1);
  double raw[10] = {};
  std::memcpy(raw, payload.data(), std::min(payload.size(), sizeof(raw)));
  const int count = handclasp::ConventionValueCount(c);
  const std::vector<double> values(raw, raw + count);
  CheckFromController(c, values);

  const auto pose = handclasp::PoseFromController(c, values);
  const Eigen::Vector3d tool(raw[7], raw[8], raw[9]);
  if (!pose.ok() || !tool.allFinite()) return;
  // Within the coordinate limits the server enforces (100 m points, 10 m
  // tools) the tip cannot overflow; beyond them it may, and is refused later.
  if (pose->position_mm.cwiseAbs().maxCoeff() > 1e5 || tool.cwiseAbs().maxCoeff() > 1e4) return;
  CheckTip(*pose, tool, handclasp::TipPoint(*pose, tool), "TipPoint");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string_view payload(reinterpret_cast<const char*>(data) + 1, size - 1);
  char mode = static_cast<char>(data[0]);
  if (mode != 'p' && mode != 'c' && mode != 'b') mode = "pcb"[data[0] % 3];
  switch (mode) {
    case 'p':
      FuzzFlags(payload);
      break;
    case 'c':
      FuzzCsv(payload);
      break;
    default:
      FuzzBinary(payload);
      break;
  }
  return 0;
}
