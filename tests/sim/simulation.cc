#include "tests/sim/simulation.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <utility>

#include "core/metrics.h"
#include "core/model.h"

namespace handclasp::sim {

// Uniform on SO(3): a normalised 4-D Gaussian is a uniform unit quaternion.
Eigen::Matrix3d RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector4d q;
  do {
    q = Eigen::Vector4d(normal(rng), normal(rng), normal(rng), normal(rng));
  } while (q.norm() < 1e-12);
  q.normalize();
  // Eigen::Quaterniond's constructor takes (w, x, y, z).
  return Eigen::Quaterniond(q[0], q[1], q[2], q[3]).toRotationMatrix();
}

namespace {

constexpr double kPiLocal = 3.14159265358979323846;
double Rad(double deg) { return deg * kPiLocal / 180.0; }
double Deg(double rad) { return rad * 180.0 / kPiLocal; }

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

Eigen::Vector3d RandomUnitVector(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  } while (v.norm() < 1e-12);
  return v.normalized();
}

Pose DrawTruth(Family family, const TruthSpec& spec, std::mt19937_64& rng) {
  Pose pose;
  switch (spec.mode) {
    case TruthMode::kNominal:
      pose = NominalTruth(family);
      break;
    case TruthMode::kPaperRaw:
      pose = PaperTruth(family);
      break;
    case TruthMode::kRandomAngles: {
      pose = NominalTruth(family);
      switch (family) {
        case Family::kFloorFloor:
          pose.b1_R_b2 = RotZ(Uniform(rng, -180.0, 180.0));
          break;
        case Family::kFloorCeiling:
          pose.b1_R_b2 = RotZ(Uniform(rng, -180.0, 180.0)) * RotX(180.0);
          break;
        case Family::kFloorWall: {
          const double phi = Uniform(rng, -180.0, 180.0);
          const double psi = Uniform(rng, -180.0, 180.0);
          pose.b1_R_b2 = RotZyz(phi, 90.0, psi);
          break;
        }
        case Family::kGeneral:
          pose.b1_R_b2 = RandomRotation(rng);
          break;
      }
      break;
    }
  }
  if (spec.translation_jitter_mm > 0.0) {
    for (int k = 0; k < 3; ++k) {
      pose.b1_t_b2_mm[k] += Uniform(rng, -spec.translation_jitter_mm, spec.translation_jitter_mm);
    }
  }
  return pose;
}

// splitmix64 finaliser: decorrelates consecutive trial seeds.
std::uint64_t Mix(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

}  // namespace

std::vector<Family> AllFamilies() {
  return {Family::kFloorFloor, Family::kFloorCeiling, Family::kFloorWall, Family::kGeneral};
}

std::string_view ModelName(Family family) {
  switch (family) {
    case Family::kFloorFloor:
      return "floor:floor";
    case Family::kFloorCeiling:
      return "floor:ceiling";
    case Family::kFloorWall:
      return "floor:wall";
    case Family::kGeneral:
      return "general";
  }
  return "general";
}

std::ostream& operator<<(std::ostream& os, Family family) { return os << ModelName(family); }

std::string_view TruthModeName(TruthMode mode) {
  switch (mode) {
    case TruthMode::kNominal:
      return "nominal";
    case TruthMode::kPaperRaw:
      return "paper raw";
    case TruthMode::kRandomAngles:
      return "random angles";
  }
  return "?";
}

std::string_view LayoutKindName(LayoutKind kind) {
  switch (kind) {
    case LayoutKind::kTetrahedron:
      return "tetrahedron";
    case LayoutKind::kRandomBox:
      return "random box";
    case LayoutKind::kNearlyCoplanar:
      return "nearly coplanar";
  }
  return "?";
}

Eigen::Matrix3d RotX(double deg) {
  return Eigen::AngleAxisd(Rad(deg), Eigen::Vector3d::UnitX()).toRotationMatrix();
}
Eigen::Matrix3d RotY(double deg) {
  return Eigen::AngleAxisd(Rad(deg), Eigen::Vector3d::UnitY()).toRotationMatrix();
}
Eigen::Matrix3d RotZ(double deg) {
  return Eigen::AngleAxisd(Rad(deg), Eigen::Vector3d::UnitZ()).toRotationMatrix();
}
Eigen::Matrix3d RotZyz(double phi_deg, double theta_deg, double psi_deg) {
  return RotZ(phi_deg) * RotY(theta_deg) * RotZ(psi_deg);
}

Pose PaperTruth(Family family) {
  Pose pose;
  switch (family) {
    case Family::kFloorFloor:
      pose.b1_t_b2_mm = {37.9, 1476.5, 54.5};
      pose.b1_R_b2 = RotZyz(-0.001, 0.001, -44.500);
      break;
    case Family::kFloorCeiling:
      pose.b1_t_b2_mm = {1500.1, 500.0, 1499.9};
      pose.b1_R_b2 = RotZyz(0.0, 180.001, 0.001);
      break;
    case Family::kFloorWall:
      pose.b1_t_b2_mm = {1303.3, -102.3, 1386.3};
      pose.b1_R_b2 = RotZyz(180.0, 89.874, -179.997);
      break;
    case Family::kGeneral:
      pose.b1_t_b2_mm = {1400.0, 600.0, 900.0};
      pose.b1_R_b2 = RotZyz(35.0, 55.0, -120.0);
      break;
  }
  return pose;
}

double NearestAboutZAngleDeg(const Eigen::Matrix3d& r, const Eigen::Matrix3d& offset) {
  // |Rz(t) O - r|_F^2 is minimal where trace(Rz(t)^T r O^T) is maximal:
  // cos t (m00 + m11) + sin t (m10 - m01) + m22 with m = r O^T.
  const Eigen::Matrix3d m = r * offset.transpose();
  return Deg(std::atan2(m(1, 0) - m(0, 1), m(0, 0) + m(1, 1)));
}

Pose NominalTruth(Family family) {
  Pose pose = PaperTruth(family);
  switch (family) {
    case Family::kFloorFloor:
      pose.b1_R_b2 = RotZ(NearestAboutZAngleDeg(pose.b1_R_b2, Eigen::Matrix3d::Identity()));
      break;
    case Family::kFloorCeiling:
      pose.b1_R_b2 = RotZ(NearestAboutZAngleDeg(pose.b1_R_b2, RotX(180.0))) * RotX(180.0);
      break;
    case Family::kFloorWall:
      pose.b1_R_b2 = RotZyz(180.0, 90.0, -179.997);
      break;
    case Family::kGeneral:
      break;
  }
  return pose;
}

LayoutSpec TetrahedronLayout() {
  LayoutSpec layout;
  layout.kind = LayoutKind::kTetrahedron;
  layout.points = 4;
  return layout;
}

LayoutSpec RandomBoxLayout(int points) {
  LayoutSpec layout;
  layout.kind = LayoutKind::kRandomBox;
  layout.points = points;
  return layout;
}

LayoutSpec NearlyCoplanarLayout(int points, double out_of_plane_std_mm, bool tilted_plane) {
  LayoutSpec layout;
  layout.kind = LayoutKind::kNearlyCoplanar;
  layout.points = points;
  layout.out_of_plane_std_mm = out_of_plane_std_mm;
  layout.tilted_plane = tilted_plane;
  return layout;
}

std::string LayoutName(const LayoutSpec& layout) {
  switch (layout.kind) {
    case LayoutKind::kTetrahedron:
      return "4-point tetrahedron";
    case LayoutKind::kRandomBox:
      return std::to_string(layout.points) + " random points";
    case LayoutKind::kNearlyCoplanar:
      return std::to_string(layout.points) + " nearly coplanar points";
  }
  return "?";
}

Eigen::Vector3d WorkspaceCentre(const Pose& truth) {
  return {0.5 * truth.b1_t_b2_mm.x(), 0.5 * truth.b1_t_b2_mm.y(), 650.0};
}

std::vector<Eigen::Vector3d> MakeLayout(const LayoutSpec& layout, const Eigen::Vector3d& centre_mm,
                                        std::mt19937_64& rng) {
  std::vector<Eigen::Vector3d> points;
  switch (layout.kind) {
    case LayoutKind::kTetrahedron: {
      const double a = layout.tetra_edge_mm;
      const double h = a / std::sqrt(2.0);
      points = {centre_mm + Eigen::Vector3d(-a / 2, 0, -h / 2),
                centre_mm + Eigen::Vector3d(a / 2, 0, -h / 2),
                centre_mm + Eigen::Vector3d(0, -a / 2, h / 2),
                centre_mm + Eigen::Vector3d(0, a / 2, h / 2)};
      break;
    }
    case LayoutKind::kRandomBox: {
      const Eigen::Vector3d half = 0.5 * layout.box_extent_mm;
      for (int i = 0; i < layout.points; ++i) {
        Eigen::Vector3d p;
        for (int k = 0; k < 3; ++k) p[k] = Uniform(rng, -half[k], half[k]);
        points.emplace_back(centre_mm + p);
      }
      break;
    }
    case LayoutKind::kNearlyCoplanar: {
      // Plane basis (u, v, n): n within max tilt of +z (uniform on that
      // spherical cap), u and v at a random azimuth in the plane.
      Eigen::Matrix3d basis = Eigen::Matrix3d::Identity();
      if (layout.tilted_plane) {
        const double cos_max = std::cos(Rad(layout.max_plane_tilt_deg));
        const double tilt = std::acos(Uniform(rng, cos_max, 1.0));
        const double azimuth = Uniform(rng, -kPiLocal, kPiLocal);
        const double spin = Uniform(rng, -kPiLocal, kPiLocal);
        basis = (Eigen::AngleAxisd(azimuth, Eigen::Vector3d::UnitZ()) *
                 Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitY()) *
                 Eigen::AngleAxisd(spin, Eigen::Vector3d::UnitZ()))
                    .toRotationMatrix();
      }
      std::normal_distribution<double> off(0.0, layout.out_of_plane_std_mm);
      const double half = 0.5 * layout.plane_size_mm;
      for (int i = 0; i < layout.points; ++i) {
        const Eigen::Vector3d local(Uniform(rng, -half, half), Uniform(rng, -half, half),
                                    layout.out_of_plane_std_mm > 0 ? off(rng) : 0.0);
        points.emplace_back(centre_mm + basis * local);
      }
      break;
    }
  }
  return points;
}

NoiseSpec GaussianNoise(double sigma_mm) {
  NoiseSpec noise;
  noise.sigma1_mm = sigma_mm;
  noise.sigma2_mm = sigma_mm;
  return noise;
}

std::vector<int> AddNoise(const NoiseSpec& noise, handclasp::PointPairs& pairs,
                          std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  for (auto& pair : pairs) {
    for (int k = 0; k < 3; ++k) {
      pair.b1_p_mm[k] += noise.sigma1_mm * normal(rng);
      pair.b2_p_mm[k] += noise.sigma2_mm * normal(rng);
    }
  }
  std::vector<int> rows;
  const int n = static_cast<int>(pairs.size());
  const int k = std::clamp(noise.gross_errors, 0, n);
  if (k == 0) return rows;
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  rows.assign(order.begin(), order.begin() + k);
  std::sort(rows.begin(), rows.end());
  for (int row : rows) {
    const double magnitude = Uniform(rng, noise.gross_min_mm, noise.gross_max_mm);
    const Eigen::Vector3d error = magnitude * RandomUnitVector(rng);
    if (std::bernoulli_distribution(0.5)(rng)) {
      pairs[row].b1_p_mm += error;
    } else {
      pairs[row].b2_p_mm += error;
    }
  }
  return rows;
}

Scenario StandardScenario(Family family, const LayoutSpec& layout, double sigma_mm) {
  Scenario s;
  s.family = family;
  s.layout = layout;
  s.noise = GaussianNoise(sigma_mm);
  s.truth.mode = family == Family::kGeneral ? TruthMode::kRandomAngles : TruthMode::kNominal;
  s.name = std::string(ModelName(family)) + ", " + LayoutName(layout);
  return s;
}

std::uint64_t TrialSeed(std::uint64_t seed, int trial_index) {
  return Mix(Mix(seed) ^ static_cast<std::uint64_t>(trial_index));
}

handclasp::StatusOr<Trial> DrawTrial(const Scenario& scenario, std::mt19937_64& rng) {
  const std::string model_name =
      scenario.model_name.empty() ? std::string(ModelName(scenario.family)) : scenario.model_name;
  auto model = handclasp::ParseModel(model_name);
  if (!model.ok()) return model.status();

  const Pose truth = DrawTruth(scenario.family, scenario.truth, rng);
  const std::vector<Eigen::Vector3d> b1_points =
      MakeLayout(scenario.layout, WorkspaceCentre(truth), rng);
  return MakeTrial(truth, *model, b1_points, scenario.noise, rng);
}

Trial MakeTrial(const Pose& truth, const handclasp::Model& model,
                const std::vector<Eigen::Vector3d>& b1_points, const NoiseSpec& noise,
                std::mt19937_64& rng) {
  Trial trial;
  trial.truth = truth;
  const Eigen::Matrix3d& r = truth.b1_R_b2;
  const Eigen::Vector3d& t = truth.b1_t_b2_mm;
  for (const auto& b1_p : b1_points) {
    handclasp::PointPair pair;
    pair.b1_p_mm = b1_p;
    pair.b2_p_mm = r.transpose() * (b1_p - t);
    trial.exact.push_back(pair);
  }
  trial.problem.points = trial.exact;
  trial.problem.model = model;
  trial.gross_error_rows = AddNoise(noise, trial.problem.points, rng);
  return trial;
}

handclasp::StatusOr<Trial> DrawTrial(const Scenario& scenario, std::uint64_t seed,
                                     int trial_index) {
  std::mt19937_64 rng(TrialSeed(seed, trial_index));
  return DrawTrial(scenario, rng);
}

Method EstimatorMethod(handclasp::EstimatorKind kind, int first_points) {
  Method method;
  method.name = std::string(handclasp::EstimatorName(kind));
  if (first_points > 0) {
    method.name += " (first " + std::to_string(first_points) + ")";
  }
  method.first_points = first_points;
  method.solve = [kind](const Problem& problem) { return handclasp::Solve(problem, kind); };
  return method;
}

handclasp::Status ForEachTrial(const Scenario& scenario, int trials, std::uint64_t seed,
                               const std::function<void(int, const Trial&)>& fn) {
  for (int i = 0; i < trials; ++i) {
    auto trial = DrawTrial(scenario, seed, i);
    if (!trial.ok()) return trial.status();
    fn(i, *trial);
  }
  return handclasp::Status::Ok();
}

std::vector<MethodErrors> RunTrials(const Scenario& scenario, const std::vector<Method>& methods,
                                    int trials, std::uint64_t seed) {
  std::vector<MethodErrors> out(methods.size());
  for (std::size_t m = 0; m < methods.size(); ++m) {
    out[m].method = methods[m].name;
  }
  const handclasp::Status drawn =
      ForEachTrial(scenario, trials, seed, [&](int, const Trial& trial) {
        for (std::size_t m = 0; m < methods.size(); ++m) {
          MethodErrors& errors = out[m];
          ++errors.trials;
          Problem problem = trial.problem;
          const int k = methods[m].first_points;
          if (k > 0 && k < static_cast<int>(problem.points.size())) {
            problem.points.resize(k);
          }
          const auto solution = methods[m].solve(problem);
          if (!solution.ok()) {
            if (solution.status().code() == handclasp::StatusCode::kFailedPrecondition) {
              ++errors.refused;
            } else {
              ++errors.errors;
            }
            if (errors.first_refusal.empty()) {
              errors.first_refusal = solution.status().message();
            }
            continue;
          }
          errors.e_tran_mm.push_back(
              handclasp::ETran_mm(solution->b1_t_b2_mm, trial.truth.b1_t_b2_mm));
          errors.geodesic_deg.push_back(
              handclasp::GeodesicError_deg(solution->b1_R_b2, trial.truth.b1_R_b2));
          errors.e_rot_deg.push_back(handclasp::ERot_deg(solution->b1_R_b2, trial.truth.b1_R_b2));
        }
      });
  if (!drawn.ok()) {
    for (auto& errors : out) {
      ++errors.errors;
      if (errors.first_refusal.empty()) errors.first_refusal = drawn.message();
    }
  }
  return out;
}

double Percentile(std::vector<double> values, double p) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values.begin(), values.end());
  const double pos = std::clamp(p, 0.0, 100.0) / 100.0 * static_cast<double>(values.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, values.size() - 1);
  const double w = pos - static_cast<double>(lo);
  return (1.0 - w) * values[lo] + w * values[hi];
}

double Median(std::vector<double> values) { return Percentile(std::move(values), 50.0); }

double Mean(const std::vector<double>& values) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  return std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
}

double FractionAtMost(const std::vector<double>& values, double limit) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto count =
      std::count_if(values.begin(), values.end(), [limit](double v) { return v <= limit; });
  return static_cast<double>(count) / static_cast<double>(values.size());
}

}  // namespace handclasp::sim
