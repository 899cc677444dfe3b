#include "core/uncertainty.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <limits>

#include "core/rotation.h"
#include "core/stats.h"

namespace handclasp {
namespace {

constexpr double kLevel = 0.95;

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

}  // namespace

Eigen::MatrixXd AngleToRotationVector(const RotationFamily& family, const Eigen::Matrix3d& r) {
  switch (family.kind) {
    case FamilyKind::kAboutZ:
      return Eigen::Vector3d::UnitZ();
    case FamilyKind::kKnownTilt: {
      Eigen::MatrixXd g(3, 2);
      g.col(0) = Eigen::Vector3d::UnitZ();
      g.col(1) = r.col(2);
      return g;
    }
    case FamilyKind::kFree:
      return Eigen::Matrix3d::Identity();
  }
  return Eigen::Matrix3d::Identity();
}

namespace {

// Sum q_i and sum [q_i]x^T [q_i]x = sum (|q_i|^2 I - q_i q_i^T), q_i = R p2_i:
// with J_i = [[q_i]x G, -I] they give H = sum J_i^T J_i in one O(n) pass of
// fixed-size sums.
struct LeverSums {
  int n = 0;
  Eigen::Vector3d q = Eigen::Vector3d::Zero();
  Eigen::Matrix3d qq = Eigen::Matrix3d::Zero();
  void Add(const Eigen::Vector3d& q_i) {
    ++n;
    q += q_i;
    qq.noalias() += q_i.squaredNorm() * Eigen::Matrix3d::Identity() - q_i * q_i.transpose();
  }
};

Eigen::MatrixXd InformationFromSums(const RotationFamily& family, const Eigen::Matrix3d& b1_R_b2,
                                    const LeverSums& sums) {
  const Eigen::MatrixXd g = AngleToRotationVector(family, b1_R_b2);
  const int m = static_cast<int>(g.cols());
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(m + 3, m + 3);
  h.topLeftCorner(m, m) = g.transpose() * sums.qq * g;
  // sum ([q]x G)^T (-I) = -G^T [sum q]x^T = G^T [sum q]x.
  h.topRightCorner(m, 3) = g.transpose() * Skew(sums.q);
  h.bottomLeftCorner(3, m) = h.topRightCorner(m, 3).transpose();
  h.bottomRightCorner(3, 3) = sums.n * Eigen::Matrix3d::Identity();
  return h;
}

}  // namespace

Eigen::MatrixXd Information(const RotationFamily& family, const Eigen::Matrix3d& b1_R_b2,
                            const std::vector<Eigen::Vector3d>& b2_p_mm, StopPoller* stop) {
  LeverSums sums;
  for (const auto& p2 : b2_p_mm) {
    if (stop != nullptr && !stop->Tick().ok()) break;
    sums.Add(b1_R_b2 * p2);
  }
  return InformationFromSums(family, b1_R_b2, sums);
}

Uncertainty IntervalsFromInformation(const RotationFamily& family, const Eigen::Matrix3d& b1_R_b2,
                                     const Eigen::MatrixXd& information, double residual_sigma_mm,
                                     double dof, const std::string& source) {
  Uncertainty u;
  u.source = source;
  u.residual_sigma_mm = residual_sigma_mm;
  u.dof = dof;
  const Eigen::MatrixXd g = AngleToRotationVector(family, b1_R_b2);
  const int m = static_cast<int>(g.cols());
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(information);
  if (!(dof > 0) || !lu.isInvertible() || !(residual_sigma_mm >= 0)) return u;
  const Eigen::MatrixXd c = residual_sigma_mm * residual_sigma_mm * lu.inverse();
  if (!c.allFinite()) return u;

  Eigen::MatrixXd map = Eigen::MatrixXd::Zero(6, m + 3);  // (angles, t) -> (w, t)
  map.topLeftCorner(3, m) = g;
  map.bottomRightCorner(3, 3) = Eigen::Matrix3d::Identity();
  u.covariance = map * c * map.transpose();

  const double t_quantile = stats::StudentTTwoSided(kLevel, dof);
  for (int i = 0; i < 3; ++i) {
    u.translation_ci95_mm[i] = t_quantile * std::sqrt(std::max(0.0, u.covariance(3 + i, 3 + i)));
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(u.covariance.topLeftCorner<3, 3>());
  const Eigen::Vector3d lambda = eig.eigenvalues().cwiseMax(0.0);
  const double sum = lambda.sum(), sum2 = lambda.squaredNorm();
  if (sum > 0) {
    const double scale = sum2 / sum, eff_dof = sum * sum / sum2;
    const double bound2 = scale * eff_dof * stats::FQuantile(kLevel, eff_dof, dof);
    u.rotation_ci95_deg = RadToDeg(std::sqrt(bound2));
  }
  u.available = true;
  return u;
}

Uncertainty ComputeUncertainty(const RotationFamily& family, const PointPairs& points,
                               const std::vector<bool>& use, const Eigen::Matrix3d& b1_R_b2,
                               double rss_mm2, std::optional<double> sigma_mm,
                               const Eigen::MatrixXd* prior_precision, StopPoller* stop) {
  LeverSums sums;
  for (size_t i = 0; i < points.size(); ++i) {
    if (stop != nullptr && !stop->Tick().ok()) return Uncertainty{};
    if (use.empty() || use[i]) sums.Add(b1_R_b2 * points[i].b2_p_mm);
  }
  Eigen::MatrixXd h = InformationFromSums(family, b1_R_b2, sums);
  const double dof = 3.0 * static_cast<double>(sums.n) - family.free_parameters();
  const double s = sigma_mm ? std::sqrt(2.0) * *sigma_mm : (dof > 0 ? std::sqrt(rss_mm2 / dof) : 0);
  if (prior_precision && prior_precision->rows() == h.rows()) h += s * s * *prior_precision;
  if (sigma_mm) {
    return IntervalsFromInformation(family, b1_R_b2, h, s, std::numeric_limits<double>::infinity(),
                                    "a-priori sigma");
  }
  if (!(dof > 0)) {
    Uncertainty u;
    u.source = "residuals";
    u.dof = dof;
    return u;
  }
  return IntervalsFromInformation(family, b1_R_b2, h, s, dof, "residuals");
}

Eigen::MatrixXd TiltPriorPrecision(const RotationFamily& family, const Eigen::Matrix3d& b1_R_b2,
                                   double sigma_tilt_rad) {
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(6, 6);
  const Eigen::Vector3d z2 = b1_R_b2.col(2);
  Eigen::MatrixXd j;  // d(prior residual)/dw; dz2 = w x z2 = -[z2]x w
  if (family.kind == FamilyKind::kAboutZ) {
    j = (-Skew(z2)).topRows<2>();
  } else {
    const double s = std::hypot(z2.x(), z2.y());
    if (!(s > 1e-12)) return p;
    j = (-z2.cross(Eigen::Vector3d::UnitZ()) / s).transpose();
  }
  p.topLeftCorner<3, 3>() = j.transpose() * j / (sigma_tilt_rad * sigma_tilt_rad);
  return p;
}

}  // namespace handclasp
