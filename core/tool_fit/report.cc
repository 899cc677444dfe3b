// Uncertainty and observability of the joint fit, and what to tell the
// operator about the tool offsets.
//
// Parameters: the family's angles (as a left rotation perturbation through
// G, as in core/uncertainty.h), t, and the offset corrections restricted to
// the directions the data determine (the null space of the profile's N is
// kept at the nominal value, so it is no parameter). With
//   J_i = [ [R q2'_i]_x G,  -I,  [R1_i, -R R2_i] V ],  q2'_i = q2_i + R2_i d2,
// H = sum J_i^T J_i (+ the priors' lambda_k V^T V), the base frame's
// intervals come from the Schur complement of H on (angles, t), i.e. the
// marginal over the offsets, and the offsets' from the offsets' block of H^-1.
// An offset's observability is judged from the data alone (no prior): the
// information of its component along each direction with every other
// parameter marginalised.
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "core/rotation.h"
#include "core/stats.h"
#include "core/tolerances.h"
#include "core/tool_fit/joint.h"
#include "core/uncertainty.h"

namespace handclasp::tool_fit {

std::string Num(double v, const char* format) {
  char buf[48];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string AxisText(const Eigen::Vector3d& a) {
  // The sign of an axis carries no meaning here: show the larger component positive.
  Eigen::Vector3d v = a;
  Eigen::Index big = 0;
  v.cwiseAbs().maxCoeff(&big);
  if (v[big] < 0) v = -v;
  // Rounded first so that -0.001 prints as 0.00, not -0.00.
  const auto c = [](double x) { return Num(std::round(x * 100) / 100 + 0.0); };
  return "(" + c(v.x()) + ", " + c(v.y()) + ", " + c(v.z()) + ")";
}

const char* WristAxisFor(const Eigen::Vector3d& axis) {
  const Eigen::Vector3d c = axis.cwiseAbs();
  if (c.x() <= c.y() + 1e-9 && c.x() <= c.z() + 1e-9) return "x";
  return c.y() <= c.z() + 1e-9 ? "y" : "z";
}

namespace {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// The flange orientations of the points used, their mean (projected) and
// (1/n) sum (R_i - Rbar)^T (R_i - Rbar): v^T S v is the mean squared change
// of the flange axis v over the orientations, what the offset along v is
// seen through.
struct OrientationSpread {
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  double max_deg = 0;
};
OrientationSpread Spread(const std::vector<Eigen::Matrix3d>& r, const std::vector<char>& use) {
  OrientationSpread out;
  Eigen::Matrix3d mean = Eigen::Matrix3d::Zero();
  int n = 0;
  for (size_t i = 0; i < r.size(); ++i) {
    if (use.empty() || use[i]) {
      mean += r[i];
      ++n;
    }
  }
  if (n == 0) return out;
  mean /= n;
  const Eigen::Matrix3d mean_rotation = ProjectToSO3(mean);
  for (size_t i = 0; i < r.size(); ++i) {
    if (!(use.empty() || use[i])) continue;
    const Eigen::Matrix3d p = r[i] - mean;
    out.scatter += p.transpose() * p / n;
    out.max_deg = std::max(out.max_deg, RadToDeg(GeodesicAngle(mean_rotation, r[i])));
  }
  return out;
}

double SpreadDeg(const OrientationSpread& s, const Eigen::Vector3d& axis) {
  const double chord = std::sqrt(std::max(0.0, axis.dot(s.scatter * axis)));
  return RadToDeg(2 * std::asin(std::min(1.0, chord / 2)));
}

// Marginal information of block [first, first + size) of h, the others
// eliminated by the pseudo-inverse of their block (after scaling to unit
// diagonal: angles, mm and offsets differ by orders of magnitude). Nuisance
// directions the data cannot see (an offset component confounded with t) are
// then held fixed instead of making the whole marginal singular.
Eigen::MatrixXd Marginal(const Eigen::MatrixXd& h, int first, int size) {
  const int all = static_cast<int>(h.rows());
  std::vector<int> rest;
  for (int i = 0; i < all; ++i) {
    if (i < first || i >= first + size) rest.push_back(i);
  }
  const int r = static_cast<int>(rest.size());
  Eigen::MatrixXd hbb(size, size), hbr(size, r), hrr(r, r);
  for (int i = 0; i < size; ++i) {
    for (int j = 0; j < size; ++j) hbb(i, j) = h(first + i, first + j);
    for (int j = 0; j < r; ++j) hbr(i, j) = h(first + i, rest[j]);
  }
  for (int i = 0; i < r; ++i) {
    for (int j = 0; j < r; ++j) hrr(i, j) = h(rest[i], rest[j]);
  }
  if (r == 0) return hbb;
  Eigen::VectorXd scale(r);
  for (int i = 0; i < r; ++i) scale[i] = hrr(i, i) > 0 ? 1.0 / std::sqrt(hrr(i, i)) : 0.0;
  const Eigen::MatrixXd scaled = scale.asDiagonal() * hrr * scale.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(scaled);
  Eigen::MatrixXd pinv = Eigen::MatrixXd::Zero(r, r);
  for (int k = 0; k < r; ++k) {
    const double lambda = eig.eigenvalues()[k];
    if (lambda > 1e-10 * r) {
      pinv += eig.eigenvectors().col(k) * eig.eigenvectors().col(k).transpose() / lambda;
    }
  }
  const Eigen::MatrixXd hrr_pinv = scale.asDiagonal() * pinv * scale.asDiagonal();
  return hbb - hbr * hrr_pinv * hbr.transpose();
}

}  // namespace

void ReportJoint(const JointData& data, const std::vector<char>& use,
                 const std::array<ToolOption, 2>& tools, const RotationFamily& family,
                 const JointFit& fit, double rss_mm2, std::optional<double> sigma_mm,
                 Solution& solution) {
  const Unknowns& unknowns = fit.unknowns;
  const Eigen::Matrix3d& r = fit.b1_R_b2;
  const Eigen::MatrixXd g = AngleToRotationVector(family, r);
  const int a = static_cast<int>(g.cols());
  const int m = unknowns.count();
  const int o2 = unknowns.estimate[0] ? 3 : 0;
  int n = 0;
  // The offsets' columns of J_i, uncentred (t is a parameter here).
  const auto offset_columns = [&](int i) {
    Eigen::MatrixXd b(3, m);
    if (unknowns.estimate[0]) b.leftCols(3) = data.r1[i];
    if (unknowns.estimate[1]) b.middleCols(o2, 3) = -r * data.r2[i];
    return b;
  };
  // The observable directions V of the offsets: the profile's N (centred,
  // with the priors) at this rotation.
  Eigen::MatrixXd centred_n = Eigen::MatrixXd::Zero(m, m);
  Eigen::MatrixXd b_sum = Eigen::MatrixXd::Zero(3, m);
  for (int i = 0; i < data.size(); ++i) {
    if (!use.empty() && !use[i]) continue;
    ++n;
    const Eigen::MatrixXd b = offset_columns(i);
    centred_n += b.transpose() * b;
    b_sum += b;
  }
  centred_n -= b_sum.transpose() * b_sum / std::max(n, 1);
  for (int k = 0; k < 2; ++k) {
    if (!unknowns.estimate[k]) continue;
    const int o = k == 0 ? 0 : o2;
    centred_n.block(o, o, 3, 3) += unknowns.prior_weight[k] * Eigen::Matrix3d::Identity();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(centred_n);
  std::vector<int> kept, dropped;
  for (int k = 0; k < m; ++k) {
    (eig.eigenvalues()[k] > tol::kToolNullSpace * n ? kept : dropped).push_back(k);
  }
  Eigen::MatrixXd v(m, kept.size()), null(m, dropped.size());
  for (size_t k = 0; k < kept.size(); ++k) v.col(k) = eig.eigenvectors().col(kept[k]);
  for (size_t k = 0; k < dropped.size(); ++k) null.col(k) = eig.eigenvectors().col(dropped[k]);
  const int z = static_cast<int>(kept.size());

  // Information of (angles, t, d) over the points (unit s), then of
  // (angles, t, z) with d = V z: T^T H T, T = diag(I, V).
  Eigen::MatrixXd h_full = Eigen::MatrixXd::Zero(a + 3 + m, a + 3 + m);
  for (int i = 0; i < data.size(); ++i) {
    if (!use.empty() && !use[i]) continue;
    Eigen::MatrixXd j(3, a + 3 + m);
    const Eigen::Vector3d q2 = data.q2_mm[i] + data.r2[i] * fit.at.d_mm[1];
    j.leftCols(a) = Skew(r * q2) * g;
    j.middleCols(a, 3) = -Eigen::Matrix3d::Identity();
    j.rightCols(m) = offset_columns(i);
    h_full.noalias() += j.transpose() * j;
  }
  const int p = a + 3 + z;
  Eigen::MatrixXd to_full = Eigen::MatrixXd::Zero(a + 3 + m, p);
  to_full.topLeftCorner(a + 3, a + 3).setIdentity();
  to_full.bottomRightCorner(m, z) = v;
  Eigen::MatrixXd h = to_full.transpose() * h_full * to_full;
  Eigen::MatrixXd prior = Eigen::MatrixXd::Zero(m, m);
  for (int k = 0; k < 2; ++k) {
    if (!unknowns.estimate[k]) continue;
    const int o = k == 0 ? 0 : o2;
    prior.block(o, o, 3, 3) = unknowns.prior_weight[k] * Eigen::Matrix3d::Identity();
  }
  if (z > 0) h.bottomRightCorner(z, z) += v.transpose() * prior * v;

  const double dof = 3.0 * n - p;
  const bool known_sigma = sigma_mm.has_value();
  const double s =
      known_sigma ? std::sqrt(2.0) * *sigma_mm : (dof > 0 ? std::sqrt(rss_mm2 / dof) : 0);
  const double nu = known_sigma ? std::numeric_limits<double>::infinity() : dof;
  if (known_sigma || dof > 0) {
    solution.uncertainty = IntervalsFromInformation(family, r, Marginal(h, 0, a + 3), s, nu,
                                                    known_sigma ? "a-priori sigma" : "residuals");
  } else {
    solution.uncertainty = Uncertainty{};
    solution.uncertainty.source = "residuals";
    solution.uncertainty.dof = dof;
  }
  solution.free_parameters = p;
  solution.diagnostics.redundancy = static_cast<int>(dof);

  // The offsets' covariance in the full m-dimensional space (zero on the null space).
  Eigen::MatrixXd cov_d = Eigen::MatrixXd::Zero(m, m);
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(h);
  const bool intervals = solution.uncertainty.available && lu.isInvertible();
  if (intervals && z > 0) {
    const Eigen::MatrixXd c = s * s * lu.inverse();
    cov_d = v * c.bottomRightCorner(z, z) * v.transpose();
  }
  const double t_quantile = stats::StudentTTwoSided(0.95, nu > 0 ? nu : 1);
  solution.tools.clear();
  for (int k = 0; k < 2; ++k) {
    if (!unknowns.estimate[k]) continue;
    const int o = k == 0 ? 0 : o2;
    const std::vector<Eigen::Matrix3d>& rot = k == 0 ? data.r1 : data.r2;
    const OrientationSpread spread = Spread(rot, use);
    ToolEstimate est;
    est.robot = k + 1;
    est.nominal_mm = tools[k].nominal_mm;
    est.offset_mm = tools[k].nominal_mm + fit.at.d_mm[k];
    est.prior_sigma_mm = tools[k].prior_sigma_mm;
    est.orientation_spread_deg = spread.max_deg;
    const Eigen::Matrix3d cov = cov_d.block(o, o, 3, 3);
    for (int c = 0; c < 3; ++c) est.ci95_mm[c] = t_quantile * std::sqrt(std::max(0.0, cov(c, c)));
    // Observability from the data alone.
    const Eigen::MatrixXd info = Marginal(h_full, a + 3 + o, 3);
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> dirs(info);
    for (int c = 0; c < 3; ++c) {
      ToolDirection d;
      d.axis_flange = dirs.eigenvectors().col(c);
      const double mu = dirs.eigenvalues()[c];
      d.spread_deg = SpreadDeg(spread, d.axis_flange);
      if (!(mu > tol::kToolNullSpace * n)) {
        d.observability = Observability::kNotObservable;
        d.sigma_mm = 0;
      } else {
        d.sigma_mm = s / std::sqrt(mu);
        d.observability =
            d.sigma_mm > tol::kWeakToolFactor * s ? Observability::kWeak : Observability::kGood;
      }
      est.directions.push_back(d);
    }
    for (int c = 0; c < null.cols(); ++c) {
      const Eigen::Vector3d part = null.col(c).segment(o, 3);
      if (part.norm() > 0.5) est.unobservable_axes.push_back(part.normalized());
    }
    solution.tools.push_back(est);

    // Plain words.
    const std::string robot = std::to_string(k + 1);
    int not_observable = 0;
    for (const auto& d : est.directions) {
      not_observable += d.observability == Observability::kNotObservable ? 1 : 0;
    }
    if (not_observable == 3 || spread.max_deg < 0.5) {
      solution.warnings.push_back(
          "all flange orientations of robot " + robot + " are nearly the same (spread " +
          Num(spread.max_deg, "%.1f") + " deg): its tool offset cannot be estimated" +
          (not_observable > 0 ? " and was kept at the nominal value where the data say nothing"
                              : "") +
          "; rotate the wrist by 30 deg or more about two different flange axes at a few "
          "handclasps");
      continue;
    }
    for (const auto& d : est.directions) {
      if (d.observability == Observability::kNotObservable) {
        solution.warnings.push_back(
            "the tool " + robot + " offset along its flange axis " + AxisText(d.axis_flange) +
            " is not observable: all flange orientations of robot " + robot +
            " share that axis (they differ only by rotations about it); that component was "
            "kept at its nominal value; rotate the wrist about its flange " +
            WristAxisFor(d.axis_flange) + " axis by 30 deg or more at a few handclasps");
      } else if (d.observability == Observability::kWeak) {
        solution.warnings.push_back(
            "the tool " + robot + " offset along its flange axis " + AxisText(d.axis_flange) +
            " is weakly determined (standard deviation " + Num(d.sigma_mm) + " mm, " +
            Num(d.sigma_mm / s, "%.1f") + " times the point error" +
            (est.prior_sigma_mm ? "; the prior carries it" : "") +
            "): the flange orientations of robot " + robot + " turn that axis by only " +
            Num(d.spread_deg, "%.1f") + " deg RMS (orientation spread " +
            Num(spread.max_deg, "%.1f") + " deg); rotate the wrist about its flange " +
            WristAxisFor(d.axis_flange) + " axis by 30 deg or more at a few handclasps");
      }
    }
  }
}

}  // namespace handclasp::tool_fit

namespace handclasp {

std::vector<std::string> AdviseToolOrientations(const std::vector<ToolEstimate>& tools) {
  std::vector<std::string> advice;
  for (const ToolEstimate& t : tools) {
    const std::string robot = "robot " + std::to_string(t.robot);
    std::string turn;
    for (const ToolDirection& d : t.directions) {  // weakest first
      if (d.observability == Observability::kGood) continue;
      if (!turn.empty()) turn += "; ";
      turn += std::string("turn the wrist about its flange ") +
              tool_fit::WristAxisFor(d.axis_flange) + " axis by 30 deg or more (the offset " +
              "along " + tool_fit::AxisText(d.axis_flange) + " is " +
              (d.observability == Observability::kWeak
                   ? "weakly determined: sd " + tool_fit::Num(d.sigma_mm) + " mm"
                   : std::string("not observable")) +
              ")";
    }
    if (turn.empty()) {
      advice.push_back(robot + ": its flange orientations determine the tool offset (95% +- " +
                       tool_fit::Num(t.ci95_mm.maxCoeff()) +
                       " mm at most); keep turning the wrist by 30 deg or more between "
                       "handclasps");
    } else {
      advice.push_back(robot + ": at the next handclasps " + turn);
    }
  }
  return advice;
}

}  // namespace handclasp
