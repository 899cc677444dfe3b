#include "core/advice.h"

#include <Eigen/LU>
#include <cmath>
#include <limits>

#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp {
namespace {

constexpr double kGrowth = 1.5;
constexpr double kMinAxisFraction = 0.2;

double Score(const Eigen::MatrixXd& h, int angles, double lever2_mm2) {
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(h);
  if (!lu.isInvertible()) return std::numeric_limits<double>::infinity();
  const Eigen::MatrixXd c = lu.inverse();
  return c.bottomRightCorner(3, 3).trace() + lever2_mm2 * c.topLeftCorner(angles, angles).trace();
}

}  // namespace

Workspace DefaultWorkspace(const PointPairs& points) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(p.b1_p_mm);
    hi = hi.cwiseMax(p.b1_p_mm);
  }
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  Eigen::Vector3d extent = kGrowth * (hi - lo);
  extent = extent.cwiseMax(kMinAxisFraction * extent.maxCoeff());
  return Workspace{centre - 0.5 * extent, centre + 0.5 * extent};
}

StatusOr<Advice> Advise(const Problem& problem, const Solution& solution,
                        const AdviceOptions& options) {
  if (options.count < 1 || options.count > 50) {
    return InvalidArgument(ErrorKind::kBadOption, "--count must be between 1 and 50");
  }
  if (options.grid_per_axis < 2 || options.grid_per_axis > 41) {
    return InvalidArgument(ErrorKind::kBadOption, "the candidate grid must have 2..41 steps");
  }
  Advice advice;
  advice.workspace = options.workspace ? *options.workspace : DefaultWorkspace(problem.points);
  const Workspace& ws = advice.workspace;
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(ws.min_mm[i]) || !std::isfinite(ws.max_mm[i]) ||
        ws.min_mm[i] > ws.max_mm[i] || std::abs(ws.min_mm[i]) > tol::kMaxAbsCoordinate_mm ||
        std::abs(ws.max_mm[i]) > tol::kMaxAbsCoordinate_mm) {
      return InvalidArgument(ErrorKind::kOutOfRange,
                             "--workspace must be xmin,xmax,ymin,ymax,zmin,zmax with each min <= "
                             "max, in mm within 100 m");
    }
  }
  advice.current = solution.uncertainty;
  const double s = problem.options.sigma_mm ? std::sqrt(2.0) * *problem.options.sigma_mm
                                            : solution.uncertainty.residual_sigma_mm;
  if (!(s > 0)) {
    return FailedPrecondition(ErrorKind::kTooFewPoints,
                              "no residual scale to predict from (3n - k = 0): give --sigma-mm");
  }

  const RotationFamily family = solution.tilt_prior ? RotationFamily::Free() : problem.model.family;
  const Eigen::Matrix3d& r = solution.b1_R_b2;
  const Eigen::Vector3d& t = solution.b1_t_b2_mm;
  std::vector<Eigen::Vector3d> used;
  std::vector<bool> is_outlier(problem.points.size(), false);
  for (int i : solution.outliers) is_outlier[i] = true;
  for (size_t i = 0; i < problem.points.size(); ++i) {
    if (!is_outlier[i]) used.push_back(problem.points[i].b2_p_mm);
  }
  Eigen::MatrixXd h = Information(family, r, used);
  if (solution.tilt_prior) {
    h += s * s *
         TiltPriorPrecision(problem.model.family, r, DegToRad(*problem.options.tilt_sigma_deg));
  }
  const int angles = family.free_angles();
  const double lever2 = 0.25 * (ws.max_mm - ws.min_mm).squaredNorm();

  std::vector<Eigen::Vector3d> candidates;
  const int g = options.grid_per_axis;
  for (int i = 0; i < g; ++i)
    for (int j = 0; j < g; ++j)
      for (int k = 0; k < g; ++k) {
        const Eigen::Vector3d f(i / (g - 1.0), j / (g - 1.0), k / (g - 1.0));
        candidates.emplace_back(ws.min_mm + f.cwiseProduct(ws.max_mm - ws.min_mm));
      }

  for (int step = 0; step < options.count; ++step) {
    double best = std::numeric_limits<double>::infinity();
    int best_index = 0;
    Eigen::MatrixXd best_h;
    for (size_t c = 0; c < candidates.size(); ++c) {
      const Eigen::Vector3d b2_p = r.transpose() * (candidates[c] - t);
      const Eigen::MatrixXd h_c = h + Information(family, r, {b2_p});
      const double score = Score(h_c, angles, lever2);
      if (score < best) {
        best = score;
        best_index = static_cast<int>(c);
        best_h = h_c;
      }
    }
    if (!std::isfinite(best)) {
      return FailedPrecondition(ErrorKind::kDegenerateGeometry,
                                "no position in the workspace determines the model; widen "
                                "--workspace");
    }
    h = best_h;
    advice.b1_p_mm.push_back(candidates[best_index]);
    advice.b2_p_mm.emplace_back(r.transpose() * (candidates[best_index] - t));
  }
  const double n_after = static_cast<double>(used.size() + advice.b1_p_mm.size());
  const double dof = problem.options.sigma_mm
                         ? std::numeric_limits<double>::infinity()
                         : std::max(1.0, 3.0 * n_after - family.free_parameters());
  advice.predicted = IntervalsFromInformation(
      family, r, h, s, dof, problem.options.sigma_mm ? "a-priori sigma" : "residuals");
  return advice;
}

}  // namespace handclasp
