#include "server/compare.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "core/metrics.h"
#include "core/resource_names.h"
#include "core/rotation.h"
#include "server/status_map.h"

namespace handclasp::server {
namespace {

Eigen::Matrix3d RotationOf(const db::Calibration& c) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r(i, j) = c.b1_R_b2[3 * i + j];
  }
  return r;
}

Eigen::Vector3d TranslationOf(const db::Calibration& c) {
  return Eigen::Vector3d(c.b1_t_b2_mm[0], c.b1_t_b2_mm[1], c.b1_t_b2_mm[2]);
}

}  // namespace

MaxDisplacement MaxDisplacementOverBall(const Eigen::Matrix3d& a_R, const Eigen::Vector3d& a_t_mm,
                                        const Eigen::Matrix3d& b_R, const Eigen::Vector3d& b_t_mm,
                                        double radius_mm) {
  const Eigen::Matrix3d A = a_R - b_R;
  const Eigen::Vector3d d = a_t_mm - b_t_mm;
  const double r = radius_mm;
  auto result_at = [&](const Eigen::Vector3d& p) { return MaxDisplacement{(A * p + d).norm(), p}; };
  if (!(r > 0.0)) return result_at(Eigen::Vector3d::Zero());

  const Eigen::Matrix3d M = A.transpose() * A;
  const Eigen::Vector3d c = A.transpose() * d;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(M);
  const Eigen::Vector3d& lambda = eig.eigenvalues();  // ascending
  const Eigen::Matrix3d& V = eig.eigenvectors();
  const Eigen::Vector3d cp = V.transpose() * c;
  const double lambda_max = lambda(2);
  const double c_norm = c.norm();

  // The top eigenspace: eigenvalues equal to lambda_max up to rounding.
  const double eig_tol = 1e-12 * std::max(1.0, std::abs(lambda_max));
  bool top[3];
  double c_top2 = 0.0;
  for (int i = 0; i < 3; ++i) {
    top[i] = lambda(i) >= lambda_max - eig_tol;
    if (top[i]) c_top2 += cp(i) * cp(i);
  }

  if (c_norm == 0.0) {
    return result_at(r * V.col(2));
  }

  // Hard case: c has (numerically) no component in the top eigenspace.
  if (std::sqrt(c_top2) <= 1e-12 * c_norm) {
    Eigen::Vector3d q = Eigen::Vector3d::Zero();
    double len2 = 0.0;
    for (int i = 0; i < 3; ++i) {
      if (top[i]) continue;
      q(i) = cp(i) / (lambda_max - lambda(i));
      len2 += q(i) * q(i);
    }
    if (len2 <= r * r) {
      q(2) = std::sqrt(r * r - len2);  // index 2 is always in the top group
      MaxDisplacement best = result_at(V * q);
      q(2) = -q(2);
      MaxDisplacement other = result_at(V * q);
      return other.max_mm > best.max_mm ? other : best;
    }
  }

  // Regular case: |q(mu)| decreases from +inf to <= r on (lo, hi].
  auto norm2 = [&](double mu) {
    double s = 0.0;
    for (int i = 0; i < 3; ++i) {
      const double qi = cp(i) / (mu - lambda(i));
      s += qi * qi;
    }
    return s;
  };
  double lo = lambda_max;
  double hi = lambda_max + c_norm / r;
  for (int iter = 0; iter < 200 && hi - lo > 0.0; ++iter) {
    const double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    if (norm2(mid) > r * r) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  Eigen::Vector3d q;
  for (int i = 0; i < 3; ++i) q(i) = cp(i) / (hi - lambda(i));
  // Project onto the sphere exactly (hi leaves |q| <= r up to rounding).
  const double qn = q.norm();
  if (qn > 0.0) q *= r / qn;
  return result_at(V * q);
}

grpc::Status CompareStored(const db::Calibration& a, const db::Calibration& b, double radius,
                           v1::CompareCalibrationsResponse* response) {
  const Eigen::Matrix3d a_R = RotationOf(a), b_R = RotationOf(b);
  const Eigen::Vector3d a_t = TranslationOf(a), b_t = TranslationOf(b);
  if (!IsRotation(a_R) || !IsRotation(b_R)) {
    return FailedPreconditionError("a stored rotation is not orthonormal; cannot compare");
  }
  response->set_name_a(CalibrationName(a.cell_id, a.version));
  response->set_name_b(CalibrationName(b.cell_id, b.version));
  const Eigen::Vector3d delta = b_t - a_t;
  response->mutable_delta_translation_mm()->set_x(delta.x());
  response->mutable_delta_translation_mm()->set_y(delta.y());
  response->mutable_delta_translation_mm()->set_z(delta.z());
  response->set_translation_distance_mm(delta.norm());
  response->set_e_tran_mm(ETran_mm(a_t, b_t));
  response->set_delta_rotation_deg(RadToDeg(GeodesicAngle(a_R, b_R)));
  response->set_e_rot_deg(ERot_deg(a_R, b_R));
  response->set_workspace_radius_mm(radius);
  const MaxDisplacement md = MaxDisplacementOverBall(a_R, a_t, b_R, b_t, radius);
  response->set_max_displacement_mm(md.max_mm);
  response->mutable_max_displacement_point_mm()->set_x(md.b2_p_mm.x());
  response->mutable_max_displacement_point_mm()->set_y(md.b2_p_mm.y());
  response->mutable_max_displacement_point_mm()->set_z(md.b2_p_mm.z());
  return grpc::Status::OK;
}

}  // namespace handclasp::server
