// Uncertainty of a calibration from the Jacobian at the optimum.
//
// Model: r_i = p1_i - R p2_i - t has independent isotropic Gaussian errors of
// per-coordinate standard deviation s (tool-tip errors of both robots:
// s^2 = sigma1^2 + sigma2^2). Parameters: the family's angles and t
// (k = angles + 3). Rotations are perturbed on the left, R' = Exp(w) R, so
// the geodesic error of R is |w|; the family's angles map to w through G
// (3 x angles): G = e_z (1-DOF), [e_z, R e_z] (2-DOF), I (SO(3)).
//
//   J_i = [ [R p2_i]_x G , -I ],  H = sum J_i^T J_i,  C = s^2 H^-1,
//   s^2 = RSS / (3n - k)  (or sigma_r^2 a priori; then nu = infinity),
//   t half-width  = t_{nu, 97.5%} sqrt(C_tt,ii),
//   rotation bound: |w|^2 = sum lambda_i z_i^2 (lambda = eig(G C_aa G^T)),
//   approximated by c chi2_m (Satterthwaite: c = sum l^2 / sum l,
//   m = (sum l)^2 / sum l^2) and, with s estimated, c m F_{m, nu}(95%).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/model.h"
#include "core/point_pair.h"
#include "core/stop_poller.h"

namespace handclasp {

struct Uncertainty {
  bool available = false;        // false when 3n - k = 0 and no a-priori sigma
  std::string source;            // "residuals" or "a-priori sigma"
  double residual_sigma_mm = 0;  // s: per-coordinate std of p1 - R p2 - t
  double dof = 0;                // nu = 3n - k (infinity for a-priori sigma)
  Eigen::Vector3d translation_ci95_mm = Eigen::Vector3d::Zero();  // half-widths per axis
  double rotation_ci95_deg = 0;  // 95% bound on the geodesic rotation error
  // Covariance of (w, t): w the left rotation perturbation in robot 1's
  // frame (rad), t in mm. Rank-deficient in w for constrained families.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
};

// G of the family at R (3 x angles).
Eigen::MatrixXd AngleToRotationVector(const RotationFamily& family, const Eigen::Matrix3d& r);

// Information H = sum J_i^T J_i over the given robot-2 positions (unit s).
// O(n); with a poller, stops early (leaving H partial) once it says stop.
Eigen::MatrixXd Information(const RotationFamily& family, const Eigen::Matrix3d& b1_R_b2,
                            const std::vector<Eigen::Vector3d>& b2_p_mm,
                            StopPoller* stop = nullptr);

// Intervals from an information matrix (unit s), s and nu (nu = infinity: s known).
Uncertainty IntervalsFromInformation(const RotationFamily& family, const Eigen::Matrix3d& b1_R_b2,
                                     const Eigen::MatrixXd& information, double residual_sigma_mm,
                                     double dof, const std::string& source);

// The intervals of a solved calibration on the points marked in `use`
// (all when empty). sigma_mm: a-priori per-coordinate tool-tip error of each
// robot; s is then sqrt(2) sigma_mm and nu infinite. prior_precision (same
// size as H, absolute units: inverse covariance of prior knowledge on the
// parameters) is added as s^2 * prior_precision. With a poller it stops
// early once that says stop; the caller then discards the result and returns
// stop->status().
Uncertainty ComputeUncertainty(const RotationFamily& family, const PointPairs& points,
                               const std::vector<bool>& use, const Eigen::Matrix3d& b1_R_b2,
                               double rss_mm2, std::optional<double> sigma_mm,
                               const Eigen::MatrixXd* prior_precision = nullptr,
                               StopPoller* stop = nullptr);

// Precision (6 x 6 over (w, t)) of a tilt prior of standard deviation
// sigma_tilt_rad about the family's tilt, linearised at R.
Eigen::MatrixXd TiltPriorPrecision(const RotationFamily& family, const Eigen::Matrix3d& b1_R_b2,
                                   double sigma_tilt_rad);

}  // namespace handclasp
