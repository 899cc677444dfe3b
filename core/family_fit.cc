#include "core/family_fit.h"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <vector>

#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp {
namespace {

// trace(Rz(phi)^T N) = cos(phi) (N00 + N11) + sin(phi) (N10 - N01) + N22.
struct ZTerms {
  double a, b, c;  // N00 + N11, N10 - N01, N22
};
ZTerms TermsOf(const Eigen::Matrix3d& n) { return {n(0, 0) + n(1, 1), n(1, 0) - n(0, 1), n(2, 2)}; }

// x(psi) = x0 + x1 cos(psi) + x2 sin(psi) for x in {A, B, C}.
struct TrigLinear {
  double x0, x1, x2;
  double At(double c, double s) const { return x0 + x1 * c + x2 * s; }
  double D1(double c, double s) const { return -x1 * s + x2 * c; }
  double D2(double c, double s) const { return -x1 * c - x2 * s; }
};

class TiltObjective {
 public:
  TiltObjective(const Eigen::Matrix3d& m, double tilt_rad) {
    // Rz(psi)^T = E0 + cos(psi) E1 + sin(psi) E2.
    Eigen::Matrix3d e0 = Eigen::Matrix3d::Zero(), e1 = Eigen::Matrix3d::Zero(),
                    e2 = Eigen::Matrix3d::Zero();
    e0(2, 2) = 1;
    e1(0, 0) = e1(1, 1) = 1;
    e2(0, 1) = 1;
    e2(1, 0) = -1;
    const Eigen::Matrix3d ry_t = Ry(tilt_rad).transpose();
    const ZTerms t0 = TermsOf(m * e0 * ry_t), t1 = TermsOf(m * e1 * ry_t),
                 t2 = TermsOf(m * e2 * ry_t);
    a_ = {t0.a, t1.a, t2.a};
    b_ = {t0.b, t1.b, t2.b};
    c_ = {t0.c, t1.c, t2.c};
  }

  double Value(double psi) const {
    const double c = std::cos(psi), s = std::sin(psi);
    return std::hypot(a_.At(c, s), b_.At(c, s)) + c_.At(c, s);
  }

  // First and second derivative; false where hypot(A, B) vanishes (phi is
  // undetermined there and f is not differentiable).
  bool Derivatives(double psi, double* d1, double* d2) const {
    const double c = std::cos(psi), s = std::sin(psi);
    const double a = a_.At(c, s), b = b_.At(c, s);
    const double r = std::hypot(a, b);
    if (!(r > 1e-300)) return false;
    const double a1 = a_.D1(c, s), b1 = b_.D1(c, s);
    const double r1 = (a * a1 + b * b1) / r;
    const double r2 = (a1 * a1 + a * a_.D2(c, s) + b1 * b1 + b * b_.D2(c, s) - r1 * r1) / r;
    *d1 = r1 + c_.D1(c, s);
    *d2 = r2 + c_.D2(c, s);
    return true;
  }

  double BestPhi(double psi) const {
    const double c = std::cos(psi), s = std::sin(psi);
    return std::atan2(b_.At(c, s), a_.At(c, s));
  }
  double Magnitude(double psi) const {
    const double c = std::cos(psi), s = std::sin(psi);
    return std::hypot(a_.At(c, s), b_.At(c, s));
  }

 private:
  TrigLinear a_{}, b_{}, c_{};
};

// Maximises f on [lo, hi] (a bracket around a grid-local maximum).
double PolishMaximum(const TiltObjective& f, const double bracket_lo, const double bracket_hi) {
  constexpr double kInvPhi = 0.6180339887498949;
  double lo = bracket_lo, hi = bracket_hi;
  double x1 = hi - kInvPhi * (hi - lo), x2 = lo + kInvPhi * (hi - lo);
  double f1 = f.Value(x1), f2 = f.Value(x2);
  // Golden section down to ~1e-7 rad, where f is too flat to compare values.
  while (hi - lo > 1e-7) {
    if (f1 < f2) {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + kInvPhi * (hi - lo);
      f2 = f.Value(x2);
    } else {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - kInvPhi * (hi - lo);
      f1 = f.Value(x1);
    }
  }
  double x = 0.5 * (lo + hi);
  // Newton on f' = 0 to full precision (f is flat near its maximum, so value
  // comparisons alone stop at ~sqrt(eps); for a nearly axis-aligned tilt far
  // from the maximum). A step may not leave the grid bracket, and the
  // curvature must be that of a maximum; otherwise the golden answer stays.
  for (int i = 0; i < tol::kNewtonMaxIterations; ++i) {
    double d1 = 0, d2 = 0;
    if (!f.Derivatives(x, &d1, &d2) || !(d2 < 0)) break;
    const double step = -d1 / d2;
    const double next = x + step;
    if (next < bracket_lo || next > bracket_hi) break;
    x = next;
    if (std::abs(step) < 1e-16) break;
  }
  return x;
}

FamilyFit FitAboutZ(const RotationFamily& family, const Eigen::Matrix3d& m) {
  const ZTerms z = TermsOf(m * family.AboutZOffset().transpose());
  FamilyFit fit;
  const double magnitude = std::hypot(z.a, z.b);
  fit.determined = magnitude > tol::kRelativeRank * m.norm() && magnitude > 0;
  const double theta = std::atan2(z.b, z.a);
  fit.angles_rad = {theta, 0, 0};
  fit.rotation = family.Rotation(fit.angles_rad.data());
  fit.score = magnitude + z.c;
  return fit;
}

FamilyFit FitFree(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d& s = svd.singularValues();
  const double sign = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  FamilyFit fit;
  fit.rotation =
      svd.matrixU() * Eigen::Vector3d(1, 1, sign).asDiagonal() * svd.matrixV().transpose();
  fit.angles_rad = RotationVectorFromMatrix(fit.rotation);
  fit.score = s[0] + s[1] + sign * s[2];
  const double gap = sign > 0 ? s[1] + s[2] : s[1] - s[2];
  fit.determined = s[0] > 0 && gap > tol::kRelativeRank * s[0];
  return fit;
}

FamilyFit FitKnownTilt(const RotationFamily& family, const Eigen::Matrix3d& m) {
  const TiltObjective f(m, family.tilt_rad);
  const int n = tol::kTiltSearchGrid;
  const double h = 2.0 * kPi / n;
  std::vector<double> values(n);
  for (int i = 0; i < n; ++i) values[i] = f.Value(-kPi + i * h);

  double best_psi = -kPi, best_value = -INFINITY;
  for (int i = 0; i < n; ++i) {
    const double prev = values[(i + n - 1) % n], next = values[(i + 1) % n];
    if (values[i] < prev || values[i] < next) continue;
    const double psi_i = -kPi + i * h;
    const double psi = PolishMaximum(f, psi_i - h, psi_i + h);
    const double value = f.Value(psi);
    if (value > best_value) {
      best_value = value;
      best_psi = psi;
    }
  }
  FamilyFit fit;
  const double psi = WrapAngle(best_psi);
  const double phi = f.BestPhi(psi);
  fit.angles_rad = {phi, psi, 0};
  fit.rotation = family.Rotation(fit.angles_rad.data());
  fit.score = best_value;
  fit.determined = f.Magnitude(psi) > tol::kRelativeRank * m.norm() && m.norm() > 0;
  return fit;
}

}  // namespace

FamilyFit BestRotationInFamily(const RotationFamily& family, const Eigen::Matrix3d& m) {
  switch (family.kind) {
    case FamilyKind::kAboutZ:
      return FitAboutZ(family, m);
    case FamilyKind::kKnownTilt:
      return FitKnownTilt(family, m);
    case FamilyKind::kFree:
      return FitFree(m);
  }
  return FitFree(m);
}

PointMoments ComputeMoments(const PointPairs& points) {
  PointMoments mo;
  for (const auto& p : points) {
    mo.b1_c_mm += p.b1_p_mm;
    mo.b2_c_mm += p.b2_p_mm;
  }
  mo.b1_c_mm /= static_cast<double>(points.size());
  mo.b2_c_mm /= static_cast<double>(points.size());
  for (const auto& p : points) {
    const Eigen::Vector3d a = p.b1_p_mm - mo.b1_c_mm, b = p.b2_p_mm - mo.b2_c_mm;
    mo.m += a * b.transpose();
    mo.b1_ss_mm2 += a.squaredNorm();
    mo.b2_ss_mm2 += b.squaredNorm();
  }
  return mo;
}

PointPairs EquivalentPairs(const PointMoments& moments) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(moments.m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  PointPairs pairs(3);
  for (int j = 0; j < 3; ++j) {
    const double w = std::sqrt(std::max(0.0, svd.singularValues()[j]));
    pairs[j].b1_p_mm = w * svd.matrixU().col(j);
    pairs[j].b2_p_mm = w * svd.matrixV().col(j);
  }
  return pairs;
}

double EquivalentPairsOffset_mm2(const PointMoments& moments) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(moments.m);
  return moments.b1_ss_mm2 + moments.b2_ss_mm2 - 2 * svd.singularValues().sum();
}

}  // namespace handclasp
