#include "tests/sim/tool_simulation.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>

namespace handclasp::sim {
namespace {

Eigen::Vector3d RandomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Vector3d v(g(rng), g(rng), g(rng));
  return v.normalized();
}

Eigen::Matrix3d Turned(const Eigen::Matrix3d& base, const Eigen::Vector3d& axis_flange,
                       double angle_deg) {
  return base * Eigen::AngleAxisd(angle_deg * M_PI / 180.0, axis_flange).toRotationMatrix();
}

Eigen::Matrix3d SkewOf(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

}  // namespace

ToolTrial MakeToolTrial(const ToolScenario& scenario, std::mt19937_64& rng) {
  ToolTrial trial;
  trial.truth = NominalTruth(scenario.family);
  if (scenario.family == Family::kGeneral) trial.truth.b1_R_b2 = RandomRotation(rng);
  trial.model = *ParseModel(ModelName(scenario.family));
  trial.true_tool_mm = {scenario.tool1_mm, scenario.tool2_mm};
  for (int k = 0; k < 2; ++k) {
    trial.nominal_tool_mm[k] = trial.true_tool_mm[k] + scenario.tcp_error_mm * RandomUnit(rng);
  }
  const std::vector<Eigen::Vector3d> tips =
      MakeLayout(RandomBoxLayout(scenario.points), WorkspaceCentre(trial.truth), rng);
  // Tools pointing down at the workspace, robot 2 turned by 90 deg about its flange z.
  const Eigen::Matrix3d base1 =
      Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d base2 =
      base1 * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, scenario.noise_mm);
  const auto noisy = [&](Eigen::Vector3d v) {
    for (int c = 0; c < 3; ++c) v[c] += noise(rng);
    return v;
  };
  for (const auto& p1 : tips) {
    const Eigen::Vector3d p2 = trial.truth.b1_R_b2.transpose() * (p1 - trial.truth.b1_t_b2_mm);
    Eigen::Matrix3d r1 = base1;
    switch (scenario.orientations) {
      case OrientationSet::kSpread:
        r1 = Turned(base1, RandomUnit(rng), scenario.spread_deg);
        break;
      case OrientationSet::kSharedAxis:
        r1 = Turned(base1, Eigen::Vector3d::UnitZ(), (4 * unit(rng) - 2) * scenario.spread_deg);
        break;
      case OrientationSet::kIdentical:
        break;
    }
    const Eigen::Matrix3d r2 = Turned(base2, RandomUnit(rng), scenario.spread_deg);
    FlangePoses poses;
    poses.b1_flange.rotation = r1;
    poses.b1_flange.position_mm = noisy(p1 - r1 * trial.true_tool_mm[0]);
    poses.b2_flange.rotation = r2;
    poses.b2_flange.position_mm = noisy(p2 - r2 * trial.true_tool_mm[1]);
    trial.poses.push_back(poses);
  }
  return trial;
}

double TranslationCrb_mm2(const ToolTrial& trial, bool estimate1, bool estimate2, double sigma_mm) {
  const Eigen::Matrix3d& r = trial.truth.b1_R_b2;
  // Tangent directions of the family at the truth (left perturbations).
  Eigen::MatrixXd g;
  switch (trial.model.family.kind) {
    case FamilyKind::kAboutZ:
      g = Eigen::Vector3d::UnitZ();
      break;
    case FamilyKind::kKnownTilt:
      g.resize(3, 2);
      g << Eigen::Vector3d::UnitZ(), r.col(2);
      break;
    case FamilyKind::kFree:
      g = Eigen::Matrix3d::Identity();
      break;
  }
  const int a = static_cast<int>(g.cols());
  const int p = a + 3 + 3 * (estimate1 ? 1 : 0) + 3 * (estimate2 ? 1 : 0);
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(p, p);
  for (const auto& pose : trial.poses) {
    const Eigen::Vector3d q2 =
        pose.b2_flange.position_mm + pose.b2_flange.rotation * trial.true_tool_mm[1];
    Eigen::MatrixXd j(3, p);
    j.leftCols(a) = SkewOf(r * q2) * g;  // d/dw of -Exp(w) R q2
    j.middleCols(a, 3) = -Eigen::Matrix3d::Identity();
    int c = a + 3;
    if (estimate1) {
      j.middleCols(c, 3) = pose.b1_flange.rotation;
      c += 3;
    }
    if (estimate2) j.middleCols(c, 3) = -r * pose.b2_flange.rotation;
    h += j.transpose() * j;
  }
  // Residual noise: sigma on each robot's flange, so 2 sigma^2 per coordinate.
  const Eigen::MatrixXd cov = 2 * sigma_mm * sigma_mm * h.inverse();
  return cov.block(a, a, 3, 3).trace();
}

double TranslationError_mm(const ToolTrial& trial, const Solution& solution) {
  return (solution.b1_t_b2_mm - trial.truth.b1_t_b2_mm).norm();
}

double ToolError_mm(const ToolTrial& trial, const Solution& solution, int k) {
  for (const auto& t : solution.tools) {
    if (t.robot == k + 1) return (t.offset_mm - trial.true_tool_mm[k]).norm();
  }
  return (trial.nominal_tool_mm[k] - trial.true_tool_mm[k]).norm();
}

}  // namespace handclasp::sim
