// The paper's error metrics (eqs. 33-34) and the geodesic angle.
#pragma once

#include <Eigen/Core>

#include "core/rotation.h"

namespace handclasp {

// e_tran = |t_a - t_b|_inf, mm (eq. 34).
double ETran_mm(const Eigen::Vector3d& a_t_mm, const Eigen::Vector3d& b_t_mm);

// e_rot = |Euler(a) - Euler(b)|_inf with each difference wrapped into
// (-180, 180], degrees (eq. 33). On Euler triples as given (e.g. the paper's
// table, which prints some theta as negative), and on matrices through
// EulerZyzFromMatrix (eq. 32 and its degeneracy rule). Euler differences are
// unstable near tilt 0 and 180; always report GeodesicAngle too.
double ERot_deg(const EulerZyz& a, const EulerZyz& b);
double ERot_deg(const Eigen::Matrix3d& a_R, const Eigen::Matrix3d& b_R);

// acos((trace(a^T b) - 1) / 2) in degrees.
double GeodesicError_deg(const Eigen::Matrix3d& a_R, const Eigen::Matrix3d& b_R);

}  // namespace handclasp
