// Rotations in 3-D: elementary rotations, the paper's ZYZ Euler angles
// (eqs. 31-32), quaternions, the geodesic angle and projection onto SO(3).
//
// Conventions. All angles are radians unless a name ends in _deg. Matrices act
// on column vectors: p1 = b1_R_b2 * p2. Quaternions are stored as
// (w, x, y, z) in an Eigen::Vector4d -- NOT Eigen::Quaterniond's internal
// (x, y, z, w) order -- because that is how ABB controllers and the JSON
// output write them.
#pragma once

#include <Eigen/Core>

namespace handclasp {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double DegToRad(double deg) { return deg * (kPi / 180.0); }
inline constexpr double RadToDeg(double rad) { return rad * (180.0 / kPi); }

// Wraps an angle into (-pi, pi].
double WrapAngle(double angle_rad);

// Right-handed rotations about the base axes.
Eigen::Matrix3d Rx(double angle_rad);
Eigen::Matrix3d Ry(double angle_rad);
Eigen::Matrix3d Rz(double angle_rad);

// R = Rz(phi) * Ry(theta) * Rz(psi) (eq. 31).
struct EulerZyz {
  double phi_rad = 0.0;
  double theta_rad = 0.0;
  double psi_rad = 0.0;
};
Eigen::Matrix3d MatrixFromEulerZyz(const EulerZyz& e);

// Inverse of eq. 31 by eq. 32: phi = atan2(a_y, a_x), theta in [0, pi].
// Degeneracy rule: when the z axes are parallel (theta = 0 or pi, i.e.
// a_x = a_y = 0 to tol::kEulerDegenerate) phi is set to 0 and the rotation
// about z is carried by psi. Precondition: r is a rotation.
EulerZyz EulerZyzFromMatrix(const Eigen::Matrix3d& r);

// Unit quaternion (w, x, y, z) with w >= 0. Precondition: r is a rotation.
Eigen::Vector4d QuaternionWxyzFromMatrix(const Eigen::Matrix3d& r);
// Rotation of a quaternion (w, x, y, z); the quaternion is normalised first.
// Precondition: q is finite and non-zero.
Eigen::Matrix3d MatrixFromQuaternionWxyz(const Eigen::Vector4d& q_wxyz);

// Angle of a_R^T * b_R, in [0, pi]: acos((trace(a_R^T b_R) - 1) / 2),
// evaluated through atan2 so that it stays accurate near 0 and pi.
double GeodesicAngle(const Eigen::Matrix3d& a_R, const Eigen::Matrix3d& b_R);

// The rotation nearest to m in the Frobenius norm: U * diag(1, 1, det(U V^T)) * V^T
// from the SVD m = U S V^T. The determinant fix makes the result proper
// (det +1) even when m is closer to a reflection.
Eigen::Matrix3d ProjectToSO3(const Eigen::Matrix3d& m);

// True when r is orthonormal with det +1 to tol::kRotationCheck.
bool IsRotation(const Eigen::Matrix3d& r);

// Rotation vector (axis * angle) <-> matrix; used as SO(3) coordinates.
Eigen::Vector3d RotationVectorFromMatrix(const Eigen::Matrix3d& r);
Eigen::Matrix3d MatrixFromRotationVector(const Eigen::Vector3d& w_rad);

}  // namespace handclasp
