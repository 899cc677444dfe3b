#include "core/estimator.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/estimators/estimators.h"

namespace handclasp {

StatusOr<EstimatorKind> ParseEstimatorKind(std::string_view name) {
  if (name == "optimal") return EstimatorKind::kOptimal;
  if (name == "paper") return EstimatorKind::kPaper;
  return InvalidArgument(ErrorKind::kBadOption,
                         "unknown method '" + std::string(name) + "' (use optimal or paper)");
}

std::string_view EstimatorName(EstimatorKind kind) {
  switch (kind) {
    case EstimatorKind::kOptimal:
      return "optimal";
    case EstimatorKind::kPaper:
      return "paper";
  }
  return "?";
}

std::unique_ptr<Estimator> MakeEstimator(EstimatorKind kind) {
  switch (kind) {
    case EstimatorKind::kPaper:
      return internal::MakePaperEstimator();
    case EstimatorKind::kOptimal:
      break;
  }
  return internal::MakeOptimalEstimator();
}

StatusOr<Solution> Solve(const Problem& problem, EstimatorKind kind) {
  return MakeEstimator(kind)->Solve(problem);
}

void ComputeResiduals(const PointPairs& points, Solution& solution) {
  solution.residuals_mm.clear();
  solution.residuals_mm.reserve(points.size());
  solution.rss_mm2 = 0;
  solution.max_residual_mm = 0;
  for (const auto& p : points) {
    const double r = (p.b1_p_mm - solution.b1_R_b2 * p.b2_p_mm - solution.b1_t_b2_mm).norm();
    solution.residuals_mm.push_back(r);
    solution.rss_mm2 += r * r;
    solution.max_residual_mm = std::max(solution.max_residual_mm, r);
  }
  solution.points_used = static_cast<int>(points.size());
  solution.rms_mm =
      points.empty() ? 0.0 : std::sqrt(solution.rss_mm2 / static_cast<double>(points.size()));
}

}  // namespace handclasp
