#include "core/metrics.h"

#include <algorithm>
#include <cmath>

namespace handclasp {

double ETran_mm(const Eigen::Vector3d& a_t_mm, const Eigen::Vector3d& b_t_mm) {
  return (a_t_mm - b_t_mm).cwiseAbs().maxCoeff();
}

double ERot_deg(const EulerZyz& a, const EulerZyz& b) {
  const double d_phi = std::abs(WrapAngle(a.phi_rad - b.phi_rad));
  const double d_theta = std::abs(WrapAngle(a.theta_rad - b.theta_rad));
  const double d_psi = std::abs(WrapAngle(a.psi_rad - b.psi_rad));
  return RadToDeg(std::max({d_phi, d_theta, d_psi}));
}

double ERot_deg(const Eigen::Matrix3d& a_R, const Eigen::Matrix3d& b_R) {
  return ERot_deg(EulerZyzFromMatrix(a_R), EulerZyzFromMatrix(b_R));
}

double GeodesicError_deg(const Eigen::Matrix3d& a_R, const Eigen::Matrix3d& b_R) {
  return RadToDeg(GeodesicAngle(a_R, b_R));
}

}  // namespace handclasp
