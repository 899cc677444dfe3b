// Experiments on what a calibration reports beyond R and t, shared by the
// statistical tests (quality_test.cc) and the benchmark (accuracy_bench):
// the robust estimator under gross errors, interval coverage, the tilt prior
// off the nominal tilt and next-point advice. Each returns raw statistics;
// the callers decide what to assert or print. Fixed seeds in, the same
// numbers out.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <ostream>
#include <random>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "tests/sim/simulation.h"

namespace handclasp::sim {

// ---------------------------------------------------------------------------
// Robust estimator: 12 random points with `gross_errors` gross errors, and
// the same sets without them (same truth, layout and Gaussian noise).

struct OutlierRun {
  std::string scenario;
  MethodErrors robust;             // on the sets with gross errors
  MethodErrors optimal;            // on the sets with gross errors
  MethodErrors oracle;             // optimal on the true inliers only
  MethodErrors clean_optimal;      // optimal on the sets without gross errors
  MethodErrors clean_robust;       // robust on the sets without gross errors (if asked for)
  int bad = 0, bad_flagged = 0;    // rows with a gross error / in `outliers`
  int good = 0, good_flagged = 0;  // the other rows / in `outliers`
  int auto_not_robust = 0;         // sets where auto resolves to another
  int noise_mismatches = 0;        // clean and gross sets differ off the gross rows
  double bad_flagged_fraction() const;
  double good_flagged_fraction() const;
};

// with_clean_robust = false leaves clean_robust empty (it costs as much as
// the robust solves on the gross sets; the benchmark does not print it).
OutlierRun RunOutlierExperiment(Family family, int points, int gross_errors, int trials,
                                std::uint64_t seed, bool with_clean_robust = true);

// ---------------------------------------------------------------------------
// Interval coverage of `optimal`'s 95% intervals.

struct Coverage {
  int sets = 0;         // solved with intervals
  int refused = 0;      // FAILED_PRECONDITION
  int errors = 0;       // any other status
  int unavailable = 0;  // solved, no intervals
  int axes = 0, axes_in = 0;
  int rotations_in = 0;
  std::vector<double> t_half_width_mm;  // all axes
  std::vector<double> r_bound_deg;
  double translation() const;  // fraction of axes inside
  double rotation() const;     // fraction of sets inside
};

// Solves `trial` with `optimal` (a-priori sigma when given) and counts
// whether the truth lies inside the reported intervals.
void AccumulateCoverage(const Trial& trial, std::optional<double> apriori_sigma_mm, Coverage& c);

// The mixed-family run's kinds: 0..3 the four Family values, 4 `general`
// with a known relative tilt of 30 deg (ParseModel("general", 30)).
constexpr int kMixedKinds = 5;
std::string MixedKindName(int kind);
// One set of `kind`: random angles on the family, n random points in the
// standard box, Gaussian noise sigma_mm.
Trial MixedTrial(int kind, int n, double sigma_mm, std::mt19937_64& rng);

struct MixedCoverage {
  Coverage all;
  std::vector<Coverage> per_kind;  // kMixedKinds
};
// Set i is kind i % 5, with n uniform in [6, 20] and sigma uniform in
// [0.5, 5] mm; apriori: SolveOptions.sigma_mm = the true sigma.
MixedCoverage RunMixedCoverage(int trials, bool apriori, std::uint64_t seed);

// `points` random points on `family` (random angles), sigma uniform in
// [0.5, 5] mm, residual scale: the smallest redundancies.
Coverage RunSmallCoverage(Family family, int points, int trials, std::uint64_t seed);

// ---------------------------------------------------------------------------
// Installation check: 12 points, 3.7 mm, truth `extra_tilt_deg` off the
// declared family's tilt (random angles).

// A truth whose tilt is the family's plus extra_tilt_deg (towards 90 for
// floor:ceiling's 180), random angles.
Pose TiltedTruth(Family family, double extra_tilt_deg, std::mt19937_64& rng);

// ---------------------------------------------------------------------------
// Tilt prior: hard constraint, soft prior and the free model on the same
// sets, 12 random points, 3.7 mm, a fixed truth `off_deg` off the nominal
// tilt (floor:wall: the paper's wall robot rotated to 90 - off_deg, so 0.126
// is the paper's 89.874; floor:floor: the nominal truth times Rx(off_deg)).

struct TiltCase {
  Family family;
  double off_deg;
};

// For test names: "floor:wall, 0.126 deg off".
void PrintTo(const TiltCase& c, std::ostream* os);

struct TiltRuns {
  MethodErrors hard, prior, free;
};

TiltRuns RunTiltCase(const TiltCase& c, double prior_sigma_deg, int trials, std::uint64_t seed);

// ---------------------------------------------------------------------------
// Next-point advice: 5 points in the corner quarter (x and y below the
// centre) of the standard box, then K more either advised (Advise with the
// full box as workspace) or uniform in the box, measured with 3.7 mm noise.

struct AdviceRuns {
  std::vector<double> advised_e_tran_mm, advised_geodesic_deg;
  std::vector<double> random_e_tran_mm, random_geodesic_deg;
  int failed = 0;
  std::string first_failure;
};

AdviceRuns RunAdviceExperiment(Family family, int start_points, int added_points, int trials,
                               std::uint64_t seed);

}  // namespace handclasp::sim
