#include "client/cli/solution_json.h"

#include <cmath>
#include <string>

#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp::cli {

nlohmann::json FiniteOrNull(double value) {
  return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(nullptr);
}

nlohmann::json Vector3Json(const Eigen::Vector3d& v) {
  return {FiniteOrNull(v.x()), FiniteOrNull(v.y()), FiniteOrNull(v.z())};
}

namespace {

nlohmann::json UncertaintyJson(const Uncertainty& u) {
  // dof is 3n - k, an integer, or infinite with an a-priori sigma.
  nlohmann::json dof = nullptr;
  if (std::isfinite(u.dof)) {
    dof = u.dof == std::floor(u.dof) && std::abs(u.dof) < 1e9
              ? nlohmann::json(static_cast<long long>(u.dof))
              : nlohmann::json(u.dof);
  }
  return {
      {"available", u.available},
      {"source", u.source.empty() ? nlohmann::json(nullptr) : nlohmann::json(u.source)},
      {"residual_sigma_mm", FiniteOrNull(u.residual_sigma_mm)},
      {"dof", dof},
  };
}

nlohmann::json DiagnosticsJson(const Diagnostics& d) {
  nlohmann::json duplicates = nlohmann::json::array();
  for (const auto& [i, j] : d.duplicate_points) duplicates.push_back({i, j});
  nlohmann::json check = nullptr;
  if (d.installation_check) {
    const InstallationCheck& c = *d.installation_check;
    check = {
        {"declared_tilt_deg", FiniteOrNull(c.declared_tilt_deg)},
        {"estimated_tilt_deg", FiniteOrNull(c.estimated_tilt_deg)},
        {"ci95_deg", FiniteOrNull(c.ci95_deg)},
        {"consistent", c.consistent},
    };
  }
  return {
      {"redundancy", d.redundancy},
      {"condition_number", FiniteOrNull(d.condition_number)},
      {"weakest_direction",
       d.weakest_direction ? nlohmann::json(*d.weakest_direction) : nlohmann::json(nullptr)},
      {"duplicate_points", duplicates},
      {"duplicate_count", d.duplicate_count},
      {"duplicate_positions", d.duplicate_positions},
      {"installation_check", check},
  };
}

const char* ObservabilityName(Observability o) {
  switch (o) {
    case Observability::kGood:
      return "good";
    case Observability::kWeak:
      return "weak";
    case Observability::kNotObservable:
      return "not observable";
  }
  return "?";
}

nlohmann::json ToolsJson(const std::vector<ToolEstimate>& tools) {
  nlohmann::json out = nlohmann::json::array();
  for (const ToolEstimate& t : tools) {
    nlohmann::json directions = nlohmann::json::array();
    for (const ToolDirection& d : t.directions) {
      directions.push_back({{"axis_flange", Vector3Json(d.axis_flange)},
                            {"sigma_mm", FiniteOrNull(d.sigma_mm)},
                            {"spread_deg", FiniteOrNull(d.spread_deg)},
                            {"observability", ObservabilityName(d.observability)}});
    }
    nlohmann::json unobservable = nlohmann::json::array();
    for (const Eigen::Vector3d& a : t.unobservable_axes) unobservable.push_back(Vector3Json(a));
    out.push_back({
        {"robot", t.robot},
        {"nominal_mm", Vector3Json(t.nominal_mm)},
        {"offset_mm", Vector3Json(t.offset_mm)},
        {"correction_mm", Vector3Json(t.offset_mm - t.nominal_mm)},
        {"ci95_mm", Vector3Json(t.ci95_mm)},
        {"prior_sigma_mm",
         t.prior_sigma_mm ? FiniteOrNull(*t.prior_sigma_mm) : nlohmann::json(nullptr)},
        {"orientation_spread_deg", FiniteOrNull(t.orientation_spread_deg)},
        {"directions", directions},
        {"unobservable_axes", unobservable},
    });
  }
  return out;
}

}  // namespace

nlohmann::json SolutionToJson(const Solution& solution, const SolveRequestInfo& request) {
  const Eigen::Matrix3d& r = solution.b1_R_b2;
  const Eigen::Vector3d& t = solution.b1_t_b2_mm;
  const Eigen::Vector4d q = QuaternionWxyzFromMatrix(r);
  const EulerZyz euler = EulerZyzFromMatrix(r);

  nlohmann::json rotation = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) {
    rotation.push_back({FiniteOrNull(r(i, 0)), FiniteOrNull(r(i, 1)), FiniteOrNull(r(i, 2))});
  }
  nlohmann::json residuals = nlohmann::json::array();
  for (double residual : solution.residuals_mm) residuals.push_back(FiniteOrNull(residual));

  nlohmann::json j;
  j["model"] = solution.model.name;
  j["tilt_deg"] =
      solution.model.tilt_deg ? FiniteOrNull(*solution.model.tilt_deg) : nlohmann::json(nullptr);
  j["estimator"] = std::string(EstimatorName(solution.estimator));
  j["method_requested"] = std::string(EstimatorName(request.method_requested));
  j["rotation"] = rotation;
  j["translation_mm"] = Vector3Json(t);
  j["quaternion_wxyz"] = {FiniteOrNull(q[0]), FiniteOrNull(q[1]), FiniteOrNull(q[2]),
                          FiniteOrNull(q[3])};
  j["euler_zyz_deg"] = {FiniteOrNull(RadToDeg(euler.phi_rad)),
                        FiniteOrNull(RadToDeg(euler.theta_rad)),
                        FiniteOrNull(RadToDeg(euler.psi_rad))};
  j["rms_residual_mm"] = FiniteOrNull(solution.rms_mm);
  j["max_residual_mm"] = FiniteOrNull(solution.max_residual_mm);
  j["rss_mm2"] = FiniteOrNull(solution.rss_mm2);
  j["residuals_mm"] = residuals;
  j["points_used"] = solution.points_used;
  j["free_parameters"] = solution.free_parameters;
  j["family"] = solution.model.family.Describe();
  j["solver"] = {
      {"method", solution.summary.method},
      {"iterations", solution.summary.iterations},
      {"converged", solution.summary.converged},
      {"report", solution.summary.report},
  };

  j["outliers"] = solution.outliers;
  if (solution.robust) {
    const RobustInfo& info = *solution.robust;
    nlohmann::json outliers = nlohmann::json::array();
    for (int i : solution.outliers) {
      const double residual = i >= 0 && static_cast<size_t>(i) < solution.residuals_mm.size()
                                  ? solution.residuals_mm[i]
                                  : std::nan("");
      outliers.push_back({
          {"index", i},
          {"residual_mm", FiniteOrNull(residual)},
          {"ratio_to_scale",
           info.scale_mm > 0 ? FiniteOrNull(residual / info.scale_mm) : nlohmann::json(nullptr)},
      });
    }
    j["robust"] = {
        {"scale_mm", FiniteOrNull(info.scale_mm)},
        {"threshold_mm", FiniteOrNull(info.threshold_mm)},
        {"iterations", info.iterations},
        {"outliers", outliers},
        {"outlier_count", solution.outliers.size()},
        {"expected_by_chance", FiniteOrNull(info.expected_by_chance)},
        {"chance_upper_bound", info.chance_upper_bound},
        {"chance_level", tol::kChanceOutlierLevel},
        {"worst_outliers", info.worst_outliers},
    };
  } else {
    j["robust"] = nullptr;
  }

  const Uncertainty& u = solution.uncertainty;
  j["translation_ci95_mm"] =
      u.available ? Vector3Json(u.translation_ci95_mm) : nlohmann::json(nullptr);
  j["rotation_ci95_deg"] =
      u.available ? FiniteOrNull(u.rotation_ci95_deg) : nlohmann::json(nullptr);
  j["uncertainty"] = UncertaintyJson(u);
  j["warnings"] = solution.warnings;
  j["diagnostics"] = DiagnosticsJson(solution.diagnostics);
  j["tools"] = ToolsJson(solution.tools);
  j["tilt_prior_sigma_deg"] = solution.tilt_prior && request.options.tilt_sigma_deg
                                  ? FiniteOrNull(*request.options.tilt_sigma_deg)
                                  : nlohmann::json(nullptr);
  return j;
}

}  // namespace handclasp::cli
