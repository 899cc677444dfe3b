// Robot controller pose conventions (core/README.md, "Controller pose conventions").
//
// Every controller shows a pose as a position in mm plus an orientation; what
// differs is how the orientation is written:
//   abb      X,Y,Z,q1,q2,q3,q4  unit quaternion, q1 = w
//   kuka     X,Y,Z,A,B,C        R = Rz(A) Ry(B) Rx(C), degrees
//   fanuc    X,Y,Z,W,P,R        R = Rz(R) Ry(P) Rx(W), degrees
//   yaskawa  X,Y,Z,Rx,Ry,Rz     R = Rz(Rz) Ry(Ry) Rx(Rx), degrees
//   zyz      X,Y,Z,phi,theta,psi  R = Rz(phi) Ry(theta) Rz(psi), degrees (paper)
// The values are given in that order, as the controller's screen lists them.
#pragma once

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace handclasp {

enum class Convention { kAbb, kKuka, kFanuc, kYaskawa, kZyz };

StatusOr<Convention> ParseConvention(std::string_view name);
std::string_view ConventionName(Convention c);
// Number of values a pose has in this convention: 7 for abb, 6 otherwise.
int ConventionValueCount(Convention c);
// Names of the values in order, e.g. {"X","Y","Z","A","B","C"}.
std::vector<std::string> ConventionValueNames(Convention c);

// A pose of a frame F in a base frame B: B_p = position_mm + rotation * F_p.
struct Pose {
  Eigen::Vector3d position_mm = Eigen::Vector3d::Zero();
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
};

// Reads a controller pose. Fails with kInvalidArgument on a wrong value count,
// a non-finite value, a position coordinate beyond tol::kMaxAbsCoordinate_mm
// (kOutOfRange), or an ABB quaternion whose norm is not 1 within 1e-3
// (controllers print 4-6 decimals; a larger error means a typo).
StatusOr<Pose> PoseFromController(Convention c, const std::vector<double>& values);

// Writes a pose in the controller's convention. At the singularity of the
// Rz Ry Rx conventions (B = +-90 deg) the last angle is set to 0 and the first
// carries the rotation; zyz follows eq. 32's rule (phi = 0 when theta is 0 or
// 180). ABB quaternions are written with q1 = w >= 0.
std::vector<double> ControllerFromPose(Convention c, const Pose& pose);

// The handclasp point of a flange/TCP pose with a tool-tip offset tool_mm
// given in the pose's own frame: position + rotation * tool_mm.
Eigen::Vector3d TipPoint(const Pose& pose, const Eigen::Vector3d& tool_mm);

}  // namespace handclasp
