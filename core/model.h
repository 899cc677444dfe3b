// Installation models: robot mounts, the relative rotation family they imply
// (core/README.md, "Mounts and families"), and a model = the pair of mounts plus that family.
//
//   robot 1 / robot 2                 tilt tau  family                     free angles
//   floor/floor, ceiling/ceiling          0     Rz(theta)                       1
//   floor/ceiling, ceiling/floor        180     Rz(theta) * Rx(180)             1
//   floor or ceiling / wall, and back    90     Rz(phi) * Ry(90) * Rz(psi)      2
//   any known relative tilt             tau     Rz(phi) * Ry(tau) * Rz(psi)     2
//   wall/wall, unknown                    -     all of SO(3)                    3
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>

#include "core/status.h"

namespace handclasp {

enum class MountKind { kFloor, kWall, kCeiling, kTilted, kUnknown };

// How one robot is installed. tilt_deg is the angle between the robot's base
// z axis and the upward vertical: floor 0, wall 90, ceiling 180, tilted as
// given (0..180). For a wall robot only the tilt is known, not its direction.
struct Mount {
  MountKind kind = MountKind::kUnknown;
  double tilt_deg = 0.0;
};

// "floor" | "wall" | "ceiling" | "unknown" | "tilted:<deg>" (0 <= deg <= 180).
StatusOr<Mount> ParseMount(std::string_view text);
std::string MountName(const Mount& m);

enum class FamilyKind {
  kAboutZ,     // b1_R_b2 = Rz(theta) * R0, R0 = I (tau 0) or Rx(pi) (tau 180)
  kKnownTilt,  // b1_R_b2 = Rz(phi) * Ry(tau) * Rz(psi), 0 < tau < pi
  kFree,       // all of SO(3)
};

// The set of relative rotations an installation allows, with a
// parameterisation by angles (radians):
//   kAboutZ    angles = {theta}
//   kKnownTilt angles = {phi, psi}
//   kFree      angles = rotation vector {wx, wy, wz}
struct RotationFamily {
  FamilyKind kind = FamilyKind::kFree;
  double tilt_rad = 0.0;  // tau; meaningful for kAboutZ and kKnownTilt

  // tau in [0, pi]: picks kAboutZ at 0 and pi (to tol::kTiltAxisAligned_rad).
  static RotationFamily ForTilt(double tilt_rad);
  static RotationFamily Free() { return RotationFamily{}; }

  int free_angles() const;
  int free_parameters() const { return free_angles() + 3; }
  // R0 of the kAboutZ family.
  Eigen::Matrix3d AboutZOffset() const;
  // Precondition: angles has free_angles() entries.
  Eigen::Matrix3d Rotation(const double* angles_rad) const;
  // Angles of a rotation that is a member of the family (for kAboutZ and
  // kKnownTilt the tilt of r is ignored and the nearest angles are returned).
  Eigen::Vector3d Angles(const Eigen::Matrix3d& r) const;  // first free_angles() used
  // "Rz(theta)", "Rz(theta)*Rx(180)", "Rz(phi)*Ry(90)*Rz(psi)", "SO(3)".
  std::string Describe() const;
};

struct Model {
  std::string name;  // canonical, e.g. "floor:wall" or "general"
  Mount mount1;      // robot 1
  Mount mount2;      // robot 2
  RotationFamily family;
  // The relative tilt tau in degrees when the model fixes it, else nullopt.
  std::optional<double> tilt_deg;
};

// The family two mounts imply (the table above). Two tilted robots, or a wall
// robot with a tilted or wall one, give the free family: their tilt
// directions are unknown, so only SO(3) is certain.
RotationFamily FamilyForMounts(const Mount& mount1, const Mount& mount2);

// Parses "M1:M2" with each M as in ParseMount, or "general" (= unknown:unknown).
// tilt_deg_override, when given, replaces the family by the known-tilt family
// of that relative tilt (0..180 deg); the name stays the mount pair and
// tilt_deg reports the override.
StatusOr<Model> ParseModel(std::string_view text,
                           std::optional<double> tilt_deg_override = std::nullopt);

}  // namespace handclasp
