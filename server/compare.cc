#include "server/compare.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace handclasp::server {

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
  const Eigen::Vector3d lambda = eig.eigenvalues();  // ascending
  const Eigen::Matrix3d V = eig.eigenvectors();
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

}  // namespace handclasp::server
