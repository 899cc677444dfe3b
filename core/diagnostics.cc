#include "core/diagnostics.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>

#include "core/estimators/estimators.h"
#include "core/position_groups.h"
#include "core/rotation.h"
#include "core/stats.h"
#include "core/tolerances.h"
#include "core/uncertainty.h"
#include "core/validation.h"

namespace handclasp {
namespace {

constexpr double kDecisionLevel = 0.99;
constexpr double kReportLevel = 0.95;
// A spread axis shorter than this fraction of the longest makes the layout
// "close to a line" or "close to a plane" in the plain-words note.
constexpr double kThinSpread = 0.1;
// The eigenvalues of the conditioning matrix are exact to about this many
// times its largest: a smallest one below that, or below zero by rounding, is
// zero as far as doubles tell, and the condition number is then reported as
// kSingularCondition (finite, so that a client can print and compare it;
// exactly collinear points gave infinity, found by fuzz_solve_request).
constexpr double kRoundingEigen = 16 * std::numeric_limits<double>::epsilon();
const double kSingularCondition = std::sqrt(1.0 / kRoundingEigen);  // 1.7e7

std::string Vec(const Eigen::Vector3d& v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "(%.2f, %.2f, %.2f)", v.x() + 0.0, v.y() + 0.0, v.z() + 0.0);
  return buf;
}

std::string Num(double v, const char* fmt = "%.3g") {
  char buf[32];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// Sign-normalised direction: largest component positive, for stable text.
Eigen::Vector3d Canonical(Eigen::Vector3d v) {
  v.normalize();
  Eigen::Index i;
  v.cwiseAbs().maxCoeff(&i);
  return v[i] < 0 ? Eigen::Vector3d(-v) : v;
}

void Conditioning(const PointPairs& used, const RotationFamily& family, const Eigen::Matrix3d& r,
                  Diagnostics& d, std::vector<std::string>& warnings) {
  const int n = static_cast<int>(used.size());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : used) mean += r * p.b2_p_mm;
  mean /= n;
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  double radius2 = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d c = r * used[i].b2_p_mm - mean;
    s += Skew(c).transpose() * Skew(c);
    radius2 += c.squaredNorm();
  }
  if (!(radius2 > 0)) return;
  // Centring decouples t (information n I) from the rotation; scaling the
  // rotation block by the RMS radius makes both blocks per-point and unitless.
  const Eigen::MatrixXd g = AngleToRotationVector(family, r);
  const Eigen::MatrixXd h_w = g.transpose() * s * g / radius2;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(h_w);
  const double min_w = eig.eigenvalues()(0), max_w = eig.eigenvalues().maxCoeff();
  const double lo = std::min(min_w, 1.0), hi = std::max(max_w, 1.0);  // t block: 1
  const bool singular = !(lo > kRoundingEigen * hi);
  d.condition_number = singular ? kSingularCondition : std::sqrt(hi / lo);
  if (!(d.condition_number > tol::kPoorCondition)) return;

  const Eigen::Vector3d axis = Canonical(g * eig.eigenvectors().col(0));
  std::string shape;
  // The n x 3 cloud only here, for a poorly conditioned layout.
  Eigen::MatrixX3d cloud(n, 3);
  for (int i = 0; i < n; ++i) cloud.row(i) = (r * used[i].b2_p_mm - mean).transpose();
  const Eigen::JacobiSVD<Eigen::MatrixX3d> svd(cloud, Eigen::ComputeFullV);
  // min(n, 3) values: two points (enough for the 1-DOF families) have two, and
  // the missing one is 0 (fuzz_solve_request: reading it as a Vector3d read
  // past the end).
  Eigen::Vector3d sv = Eigen::Vector3d::Zero();
  sv.head(svd.singularValues().size()) = svd.singularValues();
  if (sv[1] < kThinSpread * sv[0]) {
    shape = "the points lie close to one line along " + Vec(Canonical(svd.matrixV().col(0)));
  } else if (sv[2] < kThinSpread * sv[0]) {
    shape = "the points lie close to one plane with normal " + Vec(Canonical(svd.matrixV().col(2)));
  } else {
    shape = "the points spread little across that axis";
  }
  d.weakest_direction = "rotation about the axis " + Vec(axis) +
                        " of robot 1's frame is weakly determined (condition number " +
                        (singular ? "at least " : "") + Num(d.condition_number) + "): " + shape +
                        "; add handclasp points far from that " +
                        (sv[1] < kThinSpread * sv[0] ? "line" : "plane");
  warnings.push_back(*d.weakest_direction);
}

// Repeated positions, grouped in linear time (position_groups.h): counts and
// the first few (leader, repeat) pairs, never a list that grows with n^2.
Status Duplicates(const PointPairs& points, Diagnostics& d, std::vector<std::string>& warnings,
                  StopPoller& stop) {
  auto groups = GroupPositions(points, tol::kDuplicate_mm, stop);
  if (!groups.ok()) return groups.status();
  std::vector<bool> repeated(points.size(), false);  // per leader
  for (size_t j = 0; j < points.size(); ++j) {
    const int leader = groups->leader[j];
    if (leader == static_cast<int>(j)) continue;
    ++d.duplicate_count;
    if (!repeated[leader]) {
      repeated[leader] = true;
      ++d.duplicate_positions;
    }
    if (static_cast<int>(d.duplicate_points.size()) < tol::kMaxDuplicateExamples) {
      d.duplicate_points.emplace_back(leader, static_cast<int>(j));
    }
  }
  if (d.duplicate_count > 0) {
    const auto& [i, j] = d.duplicate_points.front();
    warnings.push_back(std::to_string(d.duplicate_count) +
                       (d.duplicate_count == 1 ? " point repeats" : " points repeat") +
                       " an earlier position within " + Num(tol::kDuplicate_mm) +
                       " mm in both frames (" + std::to_string(d.duplicate_positions) +
                       (d.duplicate_positions == 1 ? " position" : " positions") +
                       " repeated; first: points " + std::to_string(i + 1) + " and " +
                       std::to_string(j + 1) +
                       "): a repeated push or a forgotten move adds little information");
  }
  return Status::Ok();
}

Status CheckInstallation(const PointPairs& used, const Model& model, std::optional<double> sigma_mm,
                         Diagnostics& d, std::vector<std::string>& warnings, StopPoller& stop) {
  const RotationFamily& family = model.family;
  if (family.kind == FamilyKind::kFree) return Status::Ok();
  Model free_model = model;
  free_model.family = RotationFamily::Free();
  // The coordinates were checked once for the solve; only the SO(3) geometry
  // (e.g. collinear points: SO(3) is not determined) is new here.
  if (!ValidateGeometryForFamily(used, free_model.family).ok()) return Status::Ok();
  if (Status s = stop.Tick(static_cast<std::int64_t>(used.size())); !s.ok()) return s;
  const SolveOptions no_options;
  const auto fit =
      internal::SolveOptimal(internal::ProblemView{used, free_model, no_options}, stop);
  if (stop.stopped()) return stop.status();
  if (!fit.ok()) return Status::Ok();
  const Uncertainty u = ComputeUncertainty(free_model.family, used, {}, fit->b1_R_b2, fit->rss_mm2,
                                           sigma_mm, nullptr, &stop);
  if (stop.stopped()) return stop.status();
  if (!u.available) {
    warnings.emplace_back(
        "too few points to check the declared installation (needs 3n - 6 > 0 or "
        "--sigma-mm)");
    return Status::Ok();
  }
  const Eigen::Matrix3d c_w = u.covariance.topLeftCorner<3, 3>();
  const Eigen::Vector3d z2 = fit->b1_R_b2.col(2);  // robot 2's z axis in robot 1's frame
  const double tilt = std::atan2(Eigen::Vector3d::UnitZ().cross(z2).norm(), z2.z());
  InstallationCheck check;
  check.declared_tilt_deg = RadToDeg(family.tilt_rad);
  check.estimated_tilt_deg = RadToDeg(tilt);
  if (family.kind == FamilyKind::kAboutZ) {
    // Near tilt 0 or 180 the tilt is the length of the horizontal part of z2:
    // test that 2-vector against zero (the tilt angle itself is not smooth there).
    const Eigen::Vector2d dev = z2.head<2>();
    const Eigen::Matrix<double, 2, 3> j = (-Skew(z2)).topRows<2>();
    const Eigen::Matrix2d c = j * c_w * j.transpose();
    const Eigen::FullPivLU<Eigen::Matrix2d> lu(c);
    if (!lu.isInvertible()) return Status::Ok();
    const double d2 = dev.dot(lu.solve(dev));
    check.consistent = d2 / 2.0 <= stats::FQuantile(kDecisionLevel, 2.0, u.dof);
    const double lambda_max = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(c).eigenvalues()(1);
    check.ci95_deg =
        RadToDeg(std::sqrt(2.0 * stats::FQuantile(kReportLevel, 2.0, u.dof) * lambda_max));
  } else {
    const double s = std::sin(tilt);
    if (!(s > 1e-9)) return Status::Ok();
    const Eigen::Vector3d g = -z2.cross(Eigen::Vector3d::UnitZ()) / s;
    const double sigma_tilt = std::sqrt(std::max(0.0, g.dot(c_w * g)));
    check.ci95_deg = RadToDeg(stats::StudentTTwoSided(kReportLevel, u.dof) * sigma_tilt);
    check.consistent = std::abs(tilt - family.tilt_rad) <=
                       stats::StudentTTwoSided(kDecisionLevel, u.dof) * sigma_tilt;
  }
  d.installation_check = check;
  if (!check.consistent) {
    warnings.push_back("the data put the angle between the robots' z axes at " +
                       Num(check.estimated_tilt_deg, "%.3f") + " deg (95%: +-" +
                       Num(check.ci95_deg, "%.3f") + " deg), but the " + model.name +
                       " installation fixes it at " + Num(check.declared_tilt_deg, "%.3f") +
                       " deg: check how the robots are mounted, or solve with --mount general");
  }
  return Status::Ok();
}

}  // namespace

StatusOr<Diagnostics> Diagnose(const PointPairs& points, const Model& model,
                               const std::vector<bool>& use, const std::vector<bool>& check_use,
                               const Eigen::Matrix3d& b1_R_b2, std::optional<double> sigma_mm,
                               std::vector<std::string>& warnings, StopPoller& stop) {
  // The points a mask marks: the points themselves (no copy) when it marks
  // all, else a copy of those marked into `copy`.
  const auto select = [&points, &stop](const std::vector<bool>& mask,
                                       PointPairs& copy) -> const PointPairs& {
    if (std::find(mask.begin(), mask.end(), false) == mask.end()) return points;
    copy.reserve(points.size());
    for (size_t i = 0; i < points.size() && stop.Tick().ok(); ++i) {
      if (mask[i]) copy.push_back(points[i]);
    }
    return copy;
  };
  if (Status s = stop.Poll(); !s.ok()) return s;
  PointPairs used_copy, check_copy;
  const PointPairs& used = select(use, used_copy);
  Diagnostics d;
  d.redundancy = 3 * static_cast<int>(used.size()) - model.family.free_parameters();
  if (!used.empty()) Conditioning(used, model.family, b1_R_b2, d, warnings);
  if (Status s = stop.Tick(static_cast<std::int64_t>(used.size())); !s.ok()) return s;
  if (Status s = Duplicates(points, d, warnings, stop); !s.ok()) return s;
  const PointPairs& check = select(check_use, check_copy);
  if (Status s = stop.Poll(); !s.ok()) return s;
  if (Status s = CheckInstallation(check, model, sigma_mm, d, warnings, stop); !s.ok()) return s;
  if (Status s = stop.Poll(); !s.ok()) return s;
  return d;
}

}  // namespace handclasp
