#include "core/conventions.h"

#include <cmath>
#include <string>

#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp {
namespace {

// Below this |cos B| the Rz(A) Ry(B) Rx(C) decomposition only fixes A -+ C.
constexpr double kGimbalLock = 1e-12;
constexpr double kQuaternionNormTolerance = 1e-3;

// R = Rz(a) Ry(b) Rx(c), angles in radians.
Eigen::Matrix3d FromZyx(double a, double b, double c) { return Rz(a) * Ry(b) * Rx(c); }

// Inverse of FromZyx; returns {a, b, c} in radians.
//
// Near the singularity a = atan2(r10, r00) is ill-conditioned (both are
// cos(b) times rounding), so c is not read from r21, r22 (as ill-conditioned,
// with independent errors) but from Rz(a)^T r = Ry(b) Rx(c), whose second row
// is (0, cos c, -sin c) for whatever a came out: the product Rz(a) Ry(b) Rx(c)
// then reproduces r to rounding however close b is to +-90 deg. (fuzz_pose:
// through a quaternion, b 1e-10 deg off 90 came back 3e-4 rad off.)
Eigen::Vector3d ToZyx(const Eigen::Matrix3d& r) {
  const double b = std::atan2(-r(2, 0), std::hypot(r(0, 0), r(1, 0)));
  if (std::abs(std::cos(b)) < kGimbalLock) {
    return {std::atan2(-r(0, 1), r(1, 1)), b, 0.0};
  }
  const double a = std::atan2(r(1, 0), r(0, 0));
  const double sa = std::sin(a), ca = std::cos(a);
  const double c = std::atan2(sa * r(0, 2) - ca * r(1, 2), ca * r(1, 1) - sa * r(0, 1));
  return {a, b, c};
}

}  // namespace

StatusOr<Convention> ParseConvention(std::string_view name) {
  if (name == "abb") return Convention::kAbb;
  if (name == "kuka") return Convention::kKuka;
  if (name == "fanuc") return Convention::kFanuc;
  if (name == "yaskawa") return Convention::kYaskawa;
  if (name == "zyz") return Convention::kZyz;
  return InvalidArgument(ErrorKind::kBadOption, "unknown pose convention '" + std::string(name) +
                                                    "' (use abb, kuka, fanuc, yaskawa or zyz)");
}

std::string_view ConventionName(Convention c) {
  switch (c) {
    case Convention::kAbb:
      return "abb";
    case Convention::kKuka:
      return "kuka";
    case Convention::kFanuc:
      return "fanuc";
    case Convention::kYaskawa:
      return "yaskawa";
    case Convention::kZyz:
      return "zyz";
  }
  return "?";
}

int ConventionValueCount(Convention c) { return c == Convention::kAbb ? 7 : 6; }

std::vector<std::string> ConventionValueNames(Convention c) {
  switch (c) {
    case Convention::kAbb:
      return {"X", "Y", "Z", "q1", "q2", "q3", "q4"};
    case Convention::kKuka:
      return {"X", "Y", "Z", "A", "B", "C"};
    case Convention::kFanuc:
      return {"X", "Y", "Z", "W", "P", "R"};
    case Convention::kYaskawa:
      return {"X", "Y", "Z", "Rx", "Ry", "Rz"};
    case Convention::kZyz:
      return {"X", "Y", "Z", "phi", "theta", "psi"};
  }
  return {};
}

StatusOr<Pose> PoseFromController(Convention c, const std::vector<double>& values) {
  const int want = ConventionValueCount(c);
  if (static_cast<int>(values.size()) != want) {
    return InvalidArgument(ErrorKind::kBadOption, "a " + std::string(ConventionName(c)) +
                                                      " pose has " + std::to_string(want) +
                                                      " values, got " +
                                                      std::to_string(values.size()));
  }
  const auto names = ConventionValueNames(c);
  for (int i = 0; i < want; ++i) {
    if (!std::isfinite(values[i])) {
      return InvalidArgument(ErrorKind::kNonFinite,
                             "pose value " + names[i] + " is not a finite number");
    }
  }
  for (int i = 0; i < 3; ++i) {
    // Beyond any cell: a unit mistake, and large enough that position + R * tool
    // could overflow to Inf.
    if (std::abs(values[i]) > tol::kMaxAbsCoordinate_mm) {
      return InvalidArgument(ErrorKind::kOutOfRange,
                             "pose value " + names[i] + " = " + std::to_string(values[i]) +
                                 " mm is beyond the 100 m limit (positions are millimetres)");
    }
  }
  Pose pose;
  pose.position_mm = Eigen::Vector3d(values[0], values[1], values[2]);
  const double a = DegToRad(values[3]), b = DegToRad(values[4]), d = DegToRad(values[5]);
  switch (c) {
    case Convention::kAbb: {
      const Eigen::Vector4d q(values[3], values[4], values[5], values[6]);
      if (std::abs(q.norm() - 1.0) > kQuaternionNormTolerance) {
        return InvalidArgument(ErrorKind::kOutOfRange, "ABB quaternion q1..q4 has norm " +
                                                           std::to_string(q.norm()) +
                                                           ", expected 1 (check for a typo)");
      }
      pose.rotation = MatrixFromQuaternionWxyz(q);
      break;
    }
    case Convention::kKuka:
      pose.rotation = FromZyx(a, b, d);
      break;                    // A B C
    case Convention::kFanuc:    // W P R
    case Convention::kYaskawa:  // Rx Ry Rz: the same fixed-axis X-Y-Z angles
      pose.rotation = FromZyx(d, b, a);
      break;
    case Convention::kZyz:
      pose.rotation = MatrixFromEulerZyz({a, b, d});
      break;
  }
  return pose;
}

std::vector<double> ControllerFromPose(Convention c, const Pose& pose) {
  std::vector<double> out = {pose.position_mm.x(), pose.position_mm.y(), pose.position_mm.z()};
  switch (c) {
    case Convention::kAbb: {
      const Eigen::Vector4d q = QuaternionWxyzFromMatrix(pose.rotation);
      out.insert(out.end(), {q[0], q[1], q[2], q[3]});
      break;
    }
    case Convention::kKuka: {
      const Eigen::Vector3d abc = ToZyx(pose.rotation);
      out.insert(out.end(), {RadToDeg(abc[0]), RadToDeg(abc[1]), RadToDeg(abc[2])});
      break;
    }
    case Convention::kFanuc:
    case Convention::kYaskawa: {
      const Eigen::Vector3d abc = ToZyx(pose.rotation);  // {Rz, Ry, Rx}
      out.insert(out.end(), {RadToDeg(abc[2]), RadToDeg(abc[1]), RadToDeg(abc[0])});
      break;
    }
    case Convention::kZyz: {
      const EulerZyz e = EulerZyzFromMatrix(pose.rotation);
      out.insert(out.end(), {RadToDeg(e.phi_rad), RadToDeg(e.theta_rad), RadToDeg(e.psi_rad)});
      break;
    }
  }
  return out;
}

Eigen::Vector3d TipPoint(const Pose& pose, const Eigen::Vector3d& tool_mm) {
  return pose.position_mm + pose.rotation * tool_mm;
}

}  // namespace handclasp
