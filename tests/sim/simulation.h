// Monte-Carlo simulation of handclasp calibrations: true poses, point layouts
// in the shared workspace, tool-tip noise and gross errors, and a trial runner
// that feeds the same simulated sets to several estimators.
//
// Frames and units as in core/: b1_T_b2 = (b1_R_b2, b1_t_b2) maps robot 2's
// base coordinates into robot 1's, p1 = b1_R_b2 * p2 + b1_t_b2, millimetres.
// Layouts are generated in robot 1's frame; the exact robot-2 reading is
// p2 = b1_R_b2^T * (p1 - b1_t_b2). Noise is then added to both readings
// independently, as each controller reports its own tool tip.
//
// Determinism: trial i of a run with seed S draws everything from its own
// std::mt19937_64 seeded by TrialSeed(S, i), so a trial is reproducible on its
// own and adding an estimator to a run never changes the simulated sets.
//
// The sim deliberately builds its rotations with Eigen::AngleAxisd instead of
// core's Rx/Ry/Rz, so that a convention error in core cannot cancel out.
//
// Usage:
//   sim::Scenario s = sim::StandardScenario(sim::Family::kFloorWall,
//                                           sim::RandomBoxLayout(12));
//   auto runs = sim::RunTrials(
//       s, {sim::EstimatorMethod(EstimatorKind::kPaper),
//           sim::EstimatorMethod(EstimatorKind::kOptimal)},
//       /*trials=*/500, /*seed=*/1);
//   double median = sim::Median(runs[1].e_tran_mm);  // optimal's
//
// New estimators (robust, ...) are a Method: a name and a SolveFn. Outlier
// scenarios set NoiseSpec::gross_errors (Trial::gross_error_rows says which
// rows). Coverage and next-point experiments iterate with ForEachTrial.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <ostream>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "core/estimator.h"
#include "core/point_pair.h"
#include "core/status.h"

namespace handclasp::sim {

// ---------------------------------------------------------------------------
// True poses.

struct Pose {
  Eigen::Matrix3d b1_R_b2 = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b1_t_b2_mm = Eigen::Vector3d::Zero();
};

// The installation families the simulations cover. kGeneral is an arbitrary
// relative rotation solved with the free (SO(3)) model.
enum class Family { kFloorFloor, kFloorCeiling, kFloorWall, kGeneral };

std::vector<Family> AllFamilies();
// The core model name: "floor:floor", "floor:ceiling", "floor:wall", "general".
std::string_view ModelName(Family family);
// Prints ModelName (also how GoogleTest shows a Family parameter).
std::ostream& operator<<(std::ostream& os, Family family);

// Right-handed elementary rotations (angles in degrees) and the paper's ZYZ
// Euler angles R = Rz(phi) Ry(theta) Rz(psi), built independently of core.
Eigen::Matrix3d RotX(double deg);
Eigen::Matrix3d RotY(double deg);
Eigen::Matrix3d RotZ(double deg);
Eigen::Matrix3d RotZyz(double phi_deg, double theta_deg, double psi_deg);

// The paper's Table 1 "tru" poses, exactly as printed (their tilts are 0.001,
// 180.001 and 89.874 deg, i.e. slightly off the nominal families). For
// kGeneral, which the paper does not have, a fixed pose with an oblique
// rotation: ZYZ (35, 55, -120) deg, t = (1400, 600, 900) mm.
Pose PaperTruth(Family family);

// The paper's truth projected onto the nominal family, so that the model the
// estimators assume is exactly right:
//   floor:floor    Rz(theta), the Frobenius-nearest to the paper's rotation
//                  (theta = -44.501 deg)
//   floor:ceiling  Rz(theta) * Rx(180), Frobenius-nearest
//   floor:wall     Rz(phi) * Ry(90) * Rz(psi) with the paper's phi = 180,
//                  psi = -179.997 deg
//   general        PaperTruth(kGeneral)
// The translation is the paper's in all cases.
Pose NominalTruth(Family family);

// Frobenius-nearest Rz(theta) * offset to r; offset = I or Rx(180). Returns
// theta in degrees.
double NearestAboutZAngleDeg(const Eigen::Matrix3d& r, const Eigen::Matrix3d& offset);

enum class TruthMode {
  kNominal,       // NominalTruth(family) in every trial
  kPaperRaw,      // PaperTruth(family) in every trial (slightly off-family)
  kRandomAngles,  // fresh angles per trial on the family: theta, phi, psi
                  // uniform in [-180, 180); uniform on SO(3) for kGeneral
};
// "nominal", "paper raw", "random angles".
std::string_view TruthModeName(TruthMode mode);

struct TruthSpec {
  TruthMode mode = TruthMode::kNominal;
  // Per-trial uniform offset in [-jitter, jitter] added to each axis of the
  // translation (any mode); 0 keeps the paper's translation.
  double translation_jitter_mm = 0.0;
};

// ---------------------------------------------------------------------------
// Layouts: the handclasp positions in robot 1's frame.

enum class LayoutKind {
  kTetrahedron,     // the paper's 4 points (section 3, Figure 8)
  kRandomBox,       // n points uniform in a box
  kNearlyCoplanar,  // n points on a square with a small out-of-plane spread
};

struct LayoutSpec {
  LayoutKind kind = LayoutKind::kTetrahedron;
  int points = 4;  // n; the tetrahedron always has 4

  // Tetrahedron: a regular tetrahedron of this edge length, placed with two
  // opposite edges horizontal: P1 P2 on the lower edge, P3 P4 on the upper
  // one (height edge / sqrt(2), 707 mm for 1 m edges), so P1 P2 P3 form a
  // triangle and P4 lies 816 mm off its plane. Every pair is 1 m apart, as
  // the paper asks ("1 m or more").
  double tetra_edge_mm = 1000.0;

  // Random box: the extents along x, y, z of robot 1's frame.
  Eigen::Vector3d box_extent_mm{1200.0, 1200.0, 700.0};

  // Nearly coplanar: uniform on a plane_size x plane_size square through the
  // workspace centre, Gaussian out-of-plane offsets of this std.
  double plane_size_mm = 1200.0;
  double out_of_plane_std_mm = 3.0;
  // When true the plane normal is drawn per trial uniformly within
  // max_plane_tilt_deg of the vertical, in a random direction; otherwise the
  // plane is horizontal.
  bool tilted_plane = true;
  double max_plane_tilt_deg = 90.0;
};

// "tetrahedron", "random box", "nearly coplanar".
std::string_view LayoutKindName(LayoutKind kind);

LayoutSpec TetrahedronLayout();
LayoutSpec RandomBoxLayout(int points);
LayoutSpec NearlyCoplanarLayout(int points, double out_of_plane_std_mm = 3.0,
                                bool tilted_plane = true);
// "4-point tetrahedron", "12 random points", "12 nearly coplanar points".
std::string LayoutName(const LayoutSpec& layout);

// The centre of the shared workspace for a truth: above the midpoint of the
// two base origins in x and y, at z = 650 mm in robot 1's frame, so that the
// default layouts span z = 300 .. 1000 mm (the tetrahedron 296 .. 1004 mm).
Eigen::Vector3d WorkspaceCentre(const Pose& truth);

// The layout's positions in robot 1's frame around `centre`.
std::vector<Eigen::Vector3d> MakeLayout(const LayoutSpec& layout, const Eigen::Vector3d& centre_mm,
                                        std::mt19937_64& rng);

// ---------------------------------------------------------------------------
// Measurement errors.

struct NoiseSpec {
  // Independent Gaussian error per coordinate of each robot's tool tip.
  // 3.7 mm is the level that reproduces the paper's experiment.
  double sigma1_mm = 3.7;
  double sigma2_mm = 3.7;
  // Gross errors: this many distinct points (chosen at random) get an extra
  // error of magnitude uniform in [gross_min, gross_max] mm in a uniformly
  // random direction, added to one robot's reading (robot chosen at random).
  int gross_errors = 0;
  double gross_min_mm = 30.0;
  double gross_max_mm = 80.0;
};

NoiseSpec GaussianNoise(double sigma_mm);

// ---------------------------------------------------------------------------
// Scenarios and trials.

struct Scenario {
  std::string name;  // for tables; StandardScenario fills it
  Family family = Family::kFloorFloor;
  // The model the estimators are told; empty = ModelName(family). A different
  // one (e.g. "general" on floor:wall data) tests model choice.
  std::string model_name;
  TruthSpec truth;
  LayoutSpec layout;
  NoiseSpec noise;
};

// family x layout with the paper's noise (3.7 mm). The truth is nominal for
// the installation families and random per trial (uniform on SO(3)) for
// kGeneral.
Scenario StandardScenario(Family family, const LayoutSpec& layout, double sigma_mm = 3.7);

// One simulated calibration set.
struct Trial {
  Pose truth;
  handclasp::Problem problem;         // measured points and the model
  handclasp::PointPairs exact;        // the same points without any error
  std::vector<int> gross_error_rows;  // rows with a gross error, ascending
};

std::uint64_t TrialSeed(std::uint64_t seed, int trial_index);

// Draws one trial. Fails only when the scenario's model name does not parse.
handclasp::StatusOr<Trial> DrawTrial(const Scenario& scenario, std::mt19937_64& rng);
handclasp::StatusOr<Trial> DrawTrial(const Scenario& scenario, std::uint64_t seed, int trial_index);

// A trial with a given truth, model and robot-1 positions: the exact pairs
// through the truth, then `noise` added (as DrawTrial does after drawing its
// truth and layout). For experiments whose truth or layout is not one of a
// Scenario's (off-family tilts, custom tilt families, advised points).
Trial MakeTrial(const Pose& truth, const handclasp::Model& model,
                const std::vector<Eigen::Vector3d>& b1_points, const NoiseSpec& noise,
                std::mt19937_64& rng);

// Uniform on SO(3).
Eigen::Matrix3d RandomRotation(std::mt19937_64& rng);

// Adds the scenario's noise to exact pairs; returns the gross-error rows.
std::vector<int> AddNoise(const NoiseSpec& noise, handclasp::PointPairs& pairs,
                          std::mt19937_64& rng);

// ---------------------------------------------------------------------------
// Running estimators over many trials.

using SolveFn = std::function<handclasp::StatusOr<handclasp::Solution>(const Problem&)>;

struct Method {
  std::string name;  // e.g. "paper", "optimal", "paper (first 4)"
  SolveFn solve;
  // When > 0, the method sees only the first `first_points` pairs of each
  // trial (the paper's literal 4-point procedure on a larger set).
  int first_points = 0;
};

// A core estimator as a method; the name defaults to EstimatorName(kind),
// with " (first k)" appended when first_points > 0.
Method EstimatorMethod(handclasp::EstimatorKind kind, int first_points = 0);

// Errors of one method over a run, in trial order (solved trials only).
struct MethodErrors {
  std::string method;
  std::vector<double> e_tran_mm;     // ETran_mm, inf-norm (eq. 34)
  std::vector<double> geodesic_deg;  // GeodesicError_deg
  std::vector<double> e_rot_deg;     // ERot_deg on matrices (eq. 33)
  int trials = 0;
  int refused = 0;            // FAILED_PRECONDITION (e.g. degenerate geometry)
  int errors = 0;             // any other non-OK status: a bug, never expected
  std::string first_refusal;  // message of the first refusal or error
};

// Runs every method on the same `trials` simulated sets.
std::vector<MethodErrors> RunTrials(const Scenario& scenario, const std::vector<Method>& methods,
                                    int trials, std::uint64_t seed);

// Calls fn(trial_index, trial) for each of `trials` simulated sets; for
// experiments that need more than the errors (coverage, advice, ...).
// Returns the first DrawTrial failure, if any.
handclasp::Status ForEachTrial(const Scenario& scenario, int trials, std::uint64_t seed,
                               const std::function<void(int, const Trial&)>& fn);

// ---------------------------------------------------------------------------
// Statistics. Percentiles interpolate linearly between order statistics
// (p in [0, 100]); NaN for an empty input.

double Percentile(std::vector<double> values, double p);
double Median(std::vector<double> values);
double Mean(const std::vector<double>& values);
// Fraction of values <= limit.
double FractionAtMost(const std::vector<double>& values, double limit);

}  // namespace handclasp::sim
