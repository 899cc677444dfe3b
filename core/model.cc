#include "core/model.h"

#include <charconv>
#include <cmath>
#include <sstream>
#include <vector>

#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp {
namespace {

constexpr const char* kMountHelp = "use floor, wall, ceiling, unknown or tilted:<deg> (0..180)";

std::vector<std::string_view> Split(std::string_view text, char sep) {
  std::vector<std::string_view> parts;
  size_t start = 0;
  while (true) {
    const size_t end = text.find(sep, start);
    parts.push_back(text.substr(start, end - start));
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  return parts;
}

std::optional<double> ParseNumber(std::string_view text) {
  double v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size() || !std::isfinite(v)) {
    return std::nullopt;
  }
  return v;
}

StatusOr<double> ParseTiltDeg(std::string_view text, std::string_view what) {
  const auto v = ParseNumber(text);
  if (!v || *v < 0.0 || *v > 180.0) {
    return InvalidArgument(ErrorKind::kBadOption, std::string(what) + " '" + std::string(text) +
                                                      "' must be a number of degrees in 0..180");
  }
  return *v;
}

// A robot whose z axis is vertical (up or down): its tilt relative to any
// other robot is then known from that robot's tilt alone.
bool IsVertical(const Mount& m) {
  return m.kind == MountKind::kFloor || m.kind == MountKind::kCeiling ||
         (m.kind == MountKind::kTilted && (m.tilt_deg == 0.0 || m.tilt_deg == 180.0));
}

std::string FormatDeg(double deg) {
  std::ostringstream os;
  os.precision(12);
  os << deg;
  return os.str();
}

}  // namespace

StatusOr<Mount> ParseMount(std::string_view text) {
  if (text == "floor") return Mount{MountKind::kFloor, 0.0};
  if (text == "wall") return Mount{MountKind::kWall, 90.0};
  if (text == "ceiling") return Mount{MountKind::kCeiling, 180.0};
  if (text == "unknown") return Mount{MountKind::kUnknown, 0.0};
  constexpr std::string_view kTilted = "tilted:";
  if (text.substr(0, kTilted.size()) == kTilted) {
    auto tilt = ParseTiltDeg(text.substr(kTilted.size()), "tilt of mount 'tilted:<deg>'");
    if (!tilt.ok()) return tilt.status();
    return Mount{MountKind::kTilted, *tilt};
  }
  return InvalidArgument(ErrorKind::kBadOption,
                         "unknown mount '" + std::string(text) + "' (" + kMountHelp + ")");
}

std::string MountName(const Mount& m) {
  switch (m.kind) {
    case MountKind::kFloor:
      return "floor";
    case MountKind::kWall:
      return "wall";
    case MountKind::kCeiling:
      return "ceiling";
    case MountKind::kUnknown:
      return "unknown";
    case MountKind::kTilted:
      return "tilted:" + FormatDeg(m.tilt_deg);
  }
  return "unknown";
}

RotationFamily RotationFamily::ForTilt(double tilt_rad) {
  RotationFamily f;
  if (std::abs(tilt_rad) <= tol::kTiltAxisAligned_rad) {
    f.kind = FamilyKind::kAboutZ;
    f.tilt_rad = 0.0;
  } else if (std::abs(tilt_rad - kPi) <= tol::kTiltAxisAligned_rad) {
    f.kind = FamilyKind::kAboutZ;
    f.tilt_rad = kPi;
  } else {
    f.kind = FamilyKind::kKnownTilt;
    f.tilt_rad = tilt_rad;
  }
  return f;
}

int RotationFamily::free_angles() const {
  switch (kind) {
    case FamilyKind::kAboutZ:
      return 1;
    case FamilyKind::kKnownTilt:
      return 2;
    case FamilyKind::kFree:
      return 3;
  }
  return 3;
}

Eigen::Matrix3d RotationFamily::AboutZOffset() const {
  return tilt_rad == 0.0 ? Eigen::Matrix3d::Identity() : Rx(kPi);
}

Eigen::Matrix3d RotationFamily::Rotation(const double* angles_rad) const {
  switch (kind) {
    case FamilyKind::kAboutZ:
      return Rz(angles_rad[0]) * AboutZOffset();
    case FamilyKind::kKnownTilt:
      return Rz(angles_rad[0]) * Ry(tilt_rad) * Rz(angles_rad[1]);
    case FamilyKind::kFree:
      return MatrixFromRotationVector(Eigen::Vector3d(angles_rad[0], angles_rad[1], angles_rad[2]));
  }
  return Eigen::Matrix3d::Identity();
}

Eigen::Vector3d RotationFamily::Angles(const Eigen::Matrix3d& r) const {
  switch (kind) {
    case FamilyKind::kAboutZ: {
      const Eigen::Matrix3d n = r * AboutZOffset().transpose();
      return {std::atan2(n(1, 0) - n(0, 1), n(0, 0) + n(1, 1)), 0.0, 0.0};
    }
    case FamilyKind::kKnownTilt:
      // eq. 31: a = (c_phi s_theta, s_phi s_theta, .), row 3 = (-s_theta c_psi, s_theta s_psi, .)
      return {std::atan2(r(1, 2), r(0, 2)), std::atan2(r(2, 1), -r(2, 0)), 0.0};
    case FamilyKind::kFree:
      return RotationVectorFromMatrix(r);
  }
  return Eigen::Vector3d::Zero();
}

std::string RotationFamily::Describe() const {
  switch (kind) {
    case FamilyKind::kAboutZ:
      return tilt_rad == 0.0 ? "Rz(theta)" : "Rz(theta)*Rx(180)";
    case FamilyKind::kKnownTilt:
      return "Rz(phi)*Ry(" + FormatDeg(RadToDeg(tilt_rad)) + ")*Rz(psi)";
    case FamilyKind::kFree:
      return "SO(3)";
  }
  return "SO(3)";
}

RotationFamily FamilyForMounts(const Mount& mount1, const Mount& mount2) {
  if (mount1.kind == MountKind::kUnknown || mount2.kind == MountKind::kUnknown) {
    return RotationFamily::Free();
  }
  const bool v1 = IsVertical(mount1), v2 = IsVertical(mount2);
  if (!v1 && !v2) return RotationFamily::Free();
  // One z axis is vertical: the angle between the z axes is the other robot's
  // tilt from that vertical direction (up for floor, down for ceiling).
  const Mount& vertical = v1 ? mount1 : mount2;
  const Mount& other = v1 ? mount2 : mount1;
  const double tau_deg = vertical.tilt_deg == 0.0 ? other.tilt_deg : 180.0 - other.tilt_deg;
  return RotationFamily::ForTilt(DegToRad(tau_deg));
}

StatusOr<Model> ParseModel(std::string_view text, std::optional<double> tilt_deg_override) {
  Model model;
  if (text == "general") {
    model.mount1 = Mount{MountKind::kUnknown, 0.0};
    model.mount2 = Mount{MountKind::kUnknown, 0.0};
  } else {
    // Tokens: "tilted" takes the next token as its angle.
    const auto tokens = Split(text, ':');
    std::vector<std::string> mounts;
    for (size_t i = 0; i < tokens.size(); ++i) {
      std::string m(tokens[i]);
      if (tokens[i] == "tilted" && i + 1 < tokens.size()) m += ":" + std::string(tokens[++i]);
      mounts.push_back(m);
    }
    if (mounts.size() != 2) {
      return InvalidArgument(ErrorKind::kBadOption,
                             "model '" + std::string(text) +
                                 "' must be MOUNT1:MOUNT2 (e.g. floor:wall) or general; " +
                                 kMountHelp);
    }
    auto m1 = ParseMount(mounts[0]);
    if (!m1.ok()) return m1.status();
    auto m2 = ParseMount(mounts[1]);
    if (!m2.ok()) return m2.status();
    model.mount1 = *m1;
    model.mount2 = *m2;
  }
  const bool both_unknown =
      model.mount1.kind == MountKind::kUnknown && model.mount2.kind == MountKind::kUnknown;
  model.name = both_unknown ? "general" : MountName(model.mount1) + ":" + MountName(model.mount2);
  model.family = FamilyForMounts(model.mount1, model.mount2);
  if (tilt_deg_override) {
    if (!std::isfinite(*tilt_deg_override) || *tilt_deg_override < 0 || *tilt_deg_override > 180) {
      return InvalidArgument(ErrorKind::kBadOption,
                             "--tilt-deg must be a number of degrees in 0..180");
    }
    model.family = RotationFamily::ForTilt(DegToRad(*tilt_deg_override));
  }
  if (model.family.kind != FamilyKind::kFree) {
    model.tilt_deg = tilt_deg_override ? *tilt_deg_override : RadToDeg(model.family.tilt_rad);
  }
  return model;
}

}  // namespace handclasp
