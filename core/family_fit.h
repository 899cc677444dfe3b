// The one optimisation both estimators reduce to: the rotation of a family
// that maximises trace(R^T M).
//
// Why one function serves both:
//  - point fit (optimal): with a_i, b_i the centred p1_i, p2_i,
//      sum |a_i - R b_i|^2 = sum |a_i|^2 + sum |b_i|^2 - 2 trace(R^T M),
//      M = sum a_i b_i^T  (and t = mean(p1) - R mean(p2) for any R);
//  - Frobenius projection (paper, eqs. 2-3): |R - M|_F^2 = 3 + |M|_F^2 - 2 trace(R^T M).
// So the global maximiser of trace(R^T M) over the family is the global
// optimum of either problem.
#pragma once

#include <Eigen/Core>

#include "core/model.h"
#include "core/point_pair.h"

namespace handclasp {

struct FamilyFit {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d angles_rad = Eigen::Vector3d::Zero();  // first family.free_angles() used
  double score = 0.0;                                    // trace(R^T M) at the maximum
  // False when the maximiser is not unique (M carries no information about
  // some free angle). Callers validate the geometry first; this is the
  // numerical backstop.
  bool determined = true;
};

//   kAboutZ    closed form: with N = M R0^T, theta = atan2(N10 - N01, N00 + N11)
//              (eqs. 10 and 29 are this formula for R0 = I and R0 = Rx(180));
//   kFree      Kabsch: M = U S V^T, R = U diag(1, 1, det(U V^T)) V^T;
//   kKnownTilt for fixed psi the best phi is closed form and leaves
//              f(psi) = hypot(A(psi), B(psi)) + C(psi), A, B, C linear in
//              (cos psi, sin psi); f is maximised globally by a dense grid
//              (tol::kTiltSearchGrid) with golden-section and Newton polish of
//              every grid-local maximum.
FamilyFit BestRotationInFamily(const RotationFamily& family, const Eigen::Matrix3d& m);

// Centroids of both frames and the cross-covariance
// M = sum (p1_i - c1)(p2_i - c2)^T of a non-empty point set. For any R the
// best translation is c1 - R c2.
struct PointMoments {
  Eigen::Vector3d b1_c_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d b2_c_mm = Eigen::Vector3d::Zero();
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  // sum |p1_i - c1|^2 and sum |p2_i - c2|^2: with them the centred RSS of any
  // R is b1_ss + b2_ss - 2 trace(R^T M).
  double b1_ss_mm2 = 0;
  double b2_ss_mm2 = 0;
};
PointMoments ComputeMoments(const PointPairs& points);

// Three centred pairs with the points' cross-covariance: from M = U S V^T,
// (sqrt(s_j) u_j, sqrt(s_j) v_j). For every R,
//   sum_j |a_j - R b_j|^2 = 2 (s_1 + s_2 + s_3) - 2 trace(R^T M),
// the points' centred RSS less a constant (EquivalentPairsOffset_mm2), so a
// least-squares problem in R over these 3 pairs has the points' minimiser and
// costs O(1) per evaluation instead of O(n).
PointPairs EquivalentPairs(const PointMoments& moments);
// Centred RSS of the points minus that of EquivalentPairs, for any R.
double EquivalentPairsOffset_mm2(const PointMoments& moments);

}  // namespace handclasp
