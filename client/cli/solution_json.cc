#include "client/cli/solution_json.h"

#include <string>

#include "core/rotation.h"

namespace handclasp::cli {

nlohmann::json SolutionToJson(const handclasp::Solution& solution) {
  const Eigen::Matrix3d& r = solution.b1_R_b2;
  const Eigen::Vector3d& t = solution.b1_t_b2_mm;
  const Eigen::Vector4d q = QuaternionWxyzFromMatrix(r);
  const EulerZyz euler = EulerZyzFromMatrix(r);

  nlohmann::json rotation = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) {
    rotation.push_back({r(i, 0), r(i, 1), r(i, 2)});
  }

  nlohmann::json j;
  j["model"] = solution.model.name;
  j["tilt_deg"] = solution.model.tilt_deg
                      ? nlohmann::json(*solution.model.tilt_deg)
                      : nlohmann::json(nullptr);
  j["estimator"] = std::string(EstimatorName(solution.estimator));
  j["rotation"] = rotation;
  j["translation_mm"] = {t.x(), t.y(), t.z()};
  j["quaternion_wxyz"] = {q[0], q[1], q[2], q[3]};
  j["euler_zyz_deg"] = {RadToDeg(euler.phi_rad), RadToDeg(euler.theta_rad),
                        RadToDeg(euler.psi_rad)};
  j["rms_residual_mm"] = solution.rms_mm;
  j["max_residual_mm"] = solution.max_residual_mm;
  j["rss_mm2"] = solution.rss_mm2;
  j["residuals_mm"] = solution.residuals_mm;
  j["points_used"] = solution.points_used;
  j["free_parameters"] = solution.free_parameters;
  j["family"] = solution.model.family.Describe();
  j["solver"] = {
      {"method", solution.summary.method},
      {"iterations", solution.summary.iterations},
      {"converged", solution.summary.converged},
      {"report", solution.summary.report},
  };
  return j;
}

}  // namespace handclasp::cli
