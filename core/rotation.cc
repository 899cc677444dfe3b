#include "core/rotation.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "core/tolerances.h"

namespace handclasp {

double WrapAngle(double angle_rad) {
  double a = std::remainder(angle_rad, 2.0 * kPi);  // in [-pi, pi]
  if (a <= -kPi) a += 2.0 * kPi;
  return a;
}

Eigen::Matrix3d Rx(double angle_rad) {
  const double c = std::cos(angle_rad), s = std::sin(angle_rad);
  Eigen::Matrix3d r;
  r << 1, 0, 0, 0, c, -s, 0, s, c;
  return r;
}

Eigen::Matrix3d Ry(double angle_rad) {
  const double c = std::cos(angle_rad), s = std::sin(angle_rad);
  Eigen::Matrix3d r;
  r << c, 0, s, 0, 1, 0, -s, 0, c;
  return r;
}

Eigen::Matrix3d Rz(double angle_rad) {
  const double c = std::cos(angle_rad), s = std::sin(angle_rad);
  Eigen::Matrix3d r;
  r << c, -s, 0, s, c, 0, 0, 0, 1;
  return r;
}

Eigen::Matrix3d MatrixFromEulerZyz(const EulerZyz& e) {
  return Rz(e.phi_rad) * Ry(e.theta_rad) * Rz(e.psi_rad);
}

EulerZyz EulerZyzFromMatrix(const Eigen::Matrix3d& r) {
  // Columns of r are n, o, a (eq. 7).
  const double nx = r(0, 0), ny = r(1, 0);
  const double ox = r(0, 1), oy = r(1, 1);
  const double ax = r(0, 2), ay = r(1, 2), az = r(2, 2);
  EulerZyz e;
  if (std::hypot(ax, ay) < tol::kEulerDegenerate) {
    // z axes parallel: Rz(phi) Ry(theta) Rz(psi) only fixes phi +- psi.
    e.phi_rad = 0.0;
  } else {
    e.phi_rad = std::atan2(ay, ax);
  }
  const double sp = std::sin(e.phi_rad), cp = std::cos(e.phi_rad);
  // sp * ay + cp * ax is hypot(ax, ay) >= 0 when phi = atan2(ay, ax); with phi
  // forced to 0 it is ax, whose rounding sign made theta -0 or -pi (found by
  // fuzz_pose: Rz(t) * Rx(pi), a floor:ceiling rotation, gave theta = -180).
  e.theta_rad = std::atan2(std::abs(sp * ay + cp * ax), az);
  e.psi_rad = std::atan2(-sp * nx + cp * ny, -sp * ox + cp * oy);
  return e;
}

Eigen::Vector4d QuaternionWxyzFromMatrix(const Eigen::Matrix3d& r) {
  Eigen::Quaterniond q(r);
  q.normalize();
  Eigen::Vector4d wxyz(q.w(), q.x(), q.y(), q.z());
  if (wxyz[0] < 0) wxyz = -wxyz;
  return wxyz;
}

Eigen::Matrix3d MatrixFromQuaternionWxyz(const Eigen::Vector4d& q_wxyz) {
  Eigen::Quaterniond q(q_wxyz[0], q_wxyz[1], q_wxyz[2], q_wxyz[3]);
  q.normalize();
  return q.toRotationMatrix();
}

double GeodesicAngle(const Eigen::Matrix3d& a_R, const Eigen::Matrix3d& b_R) {
  const Eigen::Matrix3d d = a_R.transpose() * b_R;
  // sin from the skew part, cos from the trace: accurate at 0 and at pi,
  // where acos alone loses half the digits.
  const Eigen::Vector3d w(d(2, 1) - d(1, 2), d(0, 2) - d(2, 0), d(1, 0) - d(0, 1));
  const double s = 0.5 * w.norm();
  const double c = 0.5 * (d.trace() - 1.0);
  return std::atan2(s, c);
}

Eigen::Matrix3d ProjectToSO3(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Vector3d d(1.0, 1.0, (u * v.transpose()).determinant() < 0 ? -1.0 : 1.0);
  return u * d.asDiagonal() * v.transpose();
}

bool IsRotation(const Eigen::Matrix3d& r) {
  if (!r.allFinite()) return false;
  const double orth = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  return orth < tol::kRotationCheck && std::abs(r.determinant() - 1.0) < tol::kRotationCheck;
}

Eigen::Vector3d RotationVectorFromMatrix(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

Eigen::Matrix3d MatrixFromRotationVector(const Eigen::Vector3d& w_rad) {
  const double angle = w_rad.norm();
  if (angle < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w_rad / angle).toRotationMatrix();
}

}  // namespace handclasp
