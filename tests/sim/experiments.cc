#include "tests/sim/experiments.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "core/advice.h"
#include "core/metrics.h"
#include "core/model.h"

namespace handclasp::sim {
namespace {

constexpr double kPaperSigma_mm = 3.7;

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

double Fraction(int count, int total) {
  return total > 0 ? static_cast<double>(count) / total : std::nan("");
}

// Records a solve's errors (or its refusal) against the truth.
void Record(const StatusOr<Solution>& s, const Pose& truth, MethodErrors& e) {
  ++e.trials;
  if (!s.ok()) {
    if (s.status().code() == StatusCode::kFailedPrecondition) {
      ++e.refused;
    } else {
      ++e.errors;
    }
    if (e.first_refusal.empty()) e.first_refusal = s.status().message();
    return;
  }
  e.e_tran_mm.push_back(ETran_mm(s->b1_t_b2_mm, truth.b1_t_b2_mm));
  e.geodesic_deg.push_back(GeodesicError_deg(s->b1_R_b2, truth.b1_R_b2));
  e.e_rot_deg.push_back(ERot_deg(s->b1_R_b2, truth.b1_R_b2));
}

Model MustParse(const std::string& name, std::optional<double> tilt_deg = std::nullopt) {
  auto model = ParseModel(name, tilt_deg);
  return model.ok() ? *model : Model{};
}

}  // namespace

double OutlierRun::bad_flagged_fraction() const { return Fraction(bad_flagged, bad); }
double OutlierRun::good_flagged_fraction() const { return Fraction(good_flagged, good); }

OutlierRun RunOutlierExperiment(Family family, int points, int gross_errors, int trials,
                                std::uint64_t seed, bool with_clean_robust) {
  const Scenario clean = StandardScenario(family, RandomBoxLayout(points), kPaperSigma_mm);
  Scenario gross = clean;
  gross.noise.gross_errors = gross_errors;
  OutlierRun run;
  run.scenario = clean.name;
  run.robust.method = "robust";
  run.optimal.method = "optimal";
  run.oracle.method = "oracle";
  run.clean_optimal.method = "optimal (no gross errors)";
  run.clean_robust.method = "robust (no gross errors)";
  for (int i = 0; i < trials; ++i) {
    // The same seed gives the same truth, layout and Gaussian noise: the
    // gross errors are drawn after the Gaussian noise.
    auto tc = DrawTrial(clean, seed, i);
    auto tg = DrawTrial(gross, seed, i);
    if (!tc.ok() || !tg.ok()) {
      ++run.noise_mismatches;
      continue;
    }
    const std::vector<int>& rows = tg->gross_error_rows;
    auto is_bad = [&rows](int k) { return std::binary_search(rows.begin(), rows.end(), k); };
    Problem inliers = tc->problem;
    inliers.points.clear();
    for (int k = 0; k < points; ++k) {
      if (is_bad(k)) continue;
      if (tc->problem.points[k].b1_p_mm != tg->problem.points[k].b1_p_mm ||
          tc->problem.points[k].b2_p_mm != tg->problem.points[k].b2_p_mm) {
        ++run.noise_mismatches;
      }
      inliers.points.push_back(tc->problem.points[k]);
    }
    const auto robust = Solve(tg->problem, EstimatorKind::kRobust);
    Record(robust, tg->truth, run.robust);
    Record(Solve(tg->problem, EstimatorKind::kOptimal), tg->truth, run.optimal);
    Record(Solve(inliers, EstimatorKind::kOptimal), tc->truth, run.oracle);
    Record(Solve(tc->problem, EstimatorKind::kOptimal), tc->truth, run.clean_optimal);
    if (with_clean_robust) {
      Record(Solve(tc->problem, EstimatorKind::kRobust), tc->truth, run.clean_robust);
    }
    if (ResolveEstimator(tg->problem, EstimatorKind::kAuto) != EstimatorKind::kRobust) {
      ++run.auto_not_robust;
    }
    if (!robust.ok()) continue;
    for (int k = 0; k < points; ++k) {
      const bool flagged =
          std::find(robust->outliers.begin(), robust->outliers.end(), k) != robust->outliers.end();
      if (is_bad(k)) {
        ++run.bad;
        run.bad_flagged += flagged ? 1 : 0;
      } else {
        ++run.good;
        run.good_flagged += flagged ? 1 : 0;
      }
    }
  }
  return run;
}

double Coverage::translation() const { return Fraction(axes_in, axes); }
double Coverage::rotation() const { return Fraction(rotations_in, sets); }

void AccumulateCoverage(const Trial& trial, std::optional<double> apriori_sigma_mm, Coverage& c) {
  Problem problem = trial.problem;
  problem.options.sigma_mm = apriori_sigma_mm;
  const auto s = Solve(problem, EstimatorKind::kOptimal);
  if (!s.ok()) {
    if (s.status().code() == StatusCode::kFailedPrecondition) {
      ++c.refused;
    } else {
      ++c.errors;
    }
    return;
  }
  if (!s->uncertainty.available) {
    ++c.unavailable;
    return;
  }
  ++c.sets;
  const Eigen::Vector3d dt = s->b1_t_b2_mm - trial.truth.b1_t_b2_mm;
  for (int k = 0; k < 3; ++k) {
    ++c.axes;
    if (std::abs(dt[k]) <= s->uncertainty.translation_ci95_mm[k]) ++c.axes_in;
    c.t_half_width_mm.push_back(s->uncertainty.translation_ci95_mm[k]);
  }
  if (GeodesicError_deg(s->b1_R_b2, trial.truth.b1_R_b2) <= s->uncertainty.rotation_ci95_deg) {
    ++c.rotations_in;
  }
  c.r_bound_deg.push_back(s->uncertainty.rotation_ci95_deg);
}

std::string MixedKindName(int kind) {
  if (kind >= 0 && kind < 4) return std::string(ModelName(AllFamilies()[kind]));
  return "general, tilt 30";
}

Trial MixedTrial(int kind, int n, double sigma_mm, std::mt19937_64& rng) {
  const LayoutSpec layout = RandomBoxLayout(n);
  if (kind >= 0 && kind < 4) {
    Scenario s = StandardScenario(AllFamilies()[kind], layout, sigma_mm);
    s.truth.mode = TruthMode::kRandomAngles;
    auto trial = DrawTrial(s, rng);
    return trial.ok() ? *trial : Trial{};
  }
  Pose truth = NominalTruth(Family::kGeneral);
  truth.b1_R_b2 = RotZyz(Uniform(rng, -180, 180), 30.0, Uniform(rng, -180, 180));
  const auto b1 = MakeLayout(layout, WorkspaceCentre(truth), rng);
  return MakeTrial(truth, MustParse("general", 30.0), b1, GaussianNoise(sigma_mm), rng);
}

MixedCoverage RunMixedCoverage(int trials, bool apriori, std::uint64_t seed) {
  MixedCoverage out;
  out.per_kind.resize(kMixedKinds);
  for (int i = 0; i < trials; ++i) {
    std::mt19937_64 rng(TrialSeed(seed, i));
    const int kind = i % kMixedKinds;
    const int n = std::uniform_int_distribution<int>(6, 20)(rng);
    const double sigma = Uniform(rng, 0.5, 5.0);
    const Trial trial = MixedTrial(kind, n, sigma, rng);
    const std::optional<double> apriori_sigma =
        apriori ? std::optional<double>(sigma) : std::nullopt;
    AccumulateCoverage(trial, apriori_sigma, out.all);
    AccumulateCoverage(trial, apriori_sigma, out.per_kind[kind]);
  }
  return out;
}

Coverage RunSmallCoverage(Family family, int points, int trials, std::uint64_t seed) {
  Scenario s = StandardScenario(family, RandomBoxLayout(points), 1.0);
  s.truth.mode = TruthMode::kRandomAngles;
  Coverage c;
  for (int i = 0; i < trials; ++i) {
    std::mt19937_64 rng(TrialSeed(seed, i));
    s.noise = GaussianNoise(Uniform(rng, 0.5, 5.0));
    auto trial = DrawTrial(s, rng);
    if (!trial.ok()) {
      ++c.errors;
      continue;
    }
    AccumulateCoverage(*trial, std::nullopt, c);
  }
  return c;
}

Pose TiltedTruth(Family family, double extra_tilt_deg, std::mt19937_64& rng) {
  Pose truth = NominalTruth(family);
  const double a = Uniform(rng, -180, 180), b = Uniform(rng, -180, 180);
  switch (family) {
    case Family::kFloorFloor:
      truth.b1_R_b2 = RotZyz(a, extra_tilt_deg, b);
      break;
    case Family::kFloorCeiling:
      truth.b1_R_b2 = RotZyz(a, 180.0 - extra_tilt_deg, b);
      break;
    case Family::kFloorWall:
    case Family::kGeneral:
      truth.b1_R_b2 = RotZyz(a, 90.0 + extra_tilt_deg, b);
      break;
  }
  return truth;
}

void PrintTo(const TiltCase& c, std::ostream* os) {
  *os << ModelName(c.family) << ", " << c.off_deg << " deg off";
}

TiltRuns RunTiltCase(const TiltCase& c, double prior_sigma_deg, int trials, std::uint64_t seed) {
  Pose truth = NominalTruth(c.family);
  if (c.family == Family::kFloorWall) {
    truth.b1_R_b2 = RotZyz(180.0, 90.0 - c.off_deg, -179.997);
  } else {
    truth.b1_R_b2 = truth.b1_R_b2 * RotX(c.off_deg);
  }
  const Model model = MustParse(std::string(ModelName(c.family)));
  const Model free = MustParse("general");
  TiltRuns runs;
  runs.hard.method = "hard constraint";
  runs.prior.method = "tilt prior";
  runs.free.method = "free (general)";
  for (int i = 0; i < trials; ++i) {
    std::mt19937_64 rng(TrialSeed(seed, i));
    const auto b1 = MakeLayout(RandomBoxLayout(12), WorkspaceCentre(truth), rng);
    const Trial trial = MakeTrial(truth, model, b1, GaussianNoise(kPaperSigma_mm), rng);
    Problem prior = trial.problem;
    prior.options.tilt_sigma_deg = prior_sigma_deg;
    Problem unconstrained = trial.problem;
    unconstrained.model = free;
    Record(Solve(trial.problem, EstimatorKind::kOptimal), truth, runs.hard);
    Record(Solve(prior, EstimatorKind::kOptimal), truth, runs.prior);
    Record(Solve(unconstrained, EstimatorKind::kOptimal), truth, runs.free);
  }
  return runs;
}

AdviceRuns RunAdviceExperiment(Family family, int start_points, int added_points, int trials,
                               std::uint64_t seed) {
  Scenario s = StandardScenario(family, RandomBoxLayout(start_points), kPaperSigma_mm);
  s.truth.mode = TruthMode::kRandomAngles;
  const Model model = MustParse(std::string(ModelName(family)));
  const NoiseSpec noise = GaussianNoise(kPaperSigma_mm);
  AdviceRuns runs;
  auto fail = [&runs](const std::string& why) {
    ++runs.failed;
    if (runs.first_failure.empty()) runs.first_failure = why;
  };
  for (int i = 0; i < trials; ++i) {
    std::mt19937_64 rng(TrialSeed(seed, i));
    auto start = DrawTrial(s, rng);  // for its truth only
    if (!start.ok()) {
      fail(start.status().message());
      continue;
    }
    const Pose truth = start->truth;
    const Eigen::Vector3d centre = WorkspaceCentre(truth);
    const Eigen::Vector3d half = 0.5 * s.layout.box_extent_mm;
    const Workspace box{centre - half, centre + half};
    std::vector<Eigen::Vector3d> b1;
    b1.reserve(start_points);
    for (int k = 0; k < start_points; ++k) {
      // One statement each: the draws stay in x, y, z order.
      const double x_mm = Uniform(rng, box.min_mm.x(), centre.x());
      const double y_mm = Uniform(rng, box.min_mm.y(), centre.y());
      const double z_mm = Uniform(rng, box.min_mm.z(), box.max_mm.z());
      b1.emplace_back(x_mm, y_mm, z_mm);
    }
    const Trial base = MakeTrial(truth, model, b1, noise, rng);
    const auto first = Solve(base.problem, EstimatorKind::kOptimal);
    if (!first.ok()) {
      fail(first.status().message());
      continue;
    }
    AdviceOptions options;
    options.count = added_points;
    options.workspace = box;
    const auto advice = Advise(base.problem, *first, options);
    if (!advice.ok()) {
      fail(advice.status().message());
      continue;
    }
    if (static_cast<int>(advice->b1_p_mm.size()) != added_points) {
      fail("wrong number of advised points");
      continue;
    }
    std::vector<Eigen::Vector3d> random_b1;
    random_b1.reserve(added_points);
    for (int k = 0; k < added_points; ++k) {
      const double x_mm = Uniform(rng, box.min_mm.x(), box.max_mm.x());
      const double y_mm = Uniform(rng, box.min_mm.y(), box.max_mm.y());
      const double z_mm = Uniform(rng, box.min_mm.z(), box.max_mm.z());
      random_b1.emplace_back(x_mm, y_mm, z_mm);
    }
    const std::pair<const std::vector<Eigen::Vector3d>*, bool> arms[] = {{&advice->b1_p_mm, true},
                                                                         {&random_b1, false}};
    for (const auto& [positions, advised] : arms) {
      const Trial added = MakeTrial(truth, model, *positions, noise, rng);
      Problem p = base.problem;
      p.points.insert(p.points.end(), added.problem.points.begin(), added.problem.points.end());
      const auto s2 = Solve(p, EstimatorKind::kOptimal);
      if (!s2.ok()) {
        fail(s2.status().message());
        continue;
      }
      const double e_tran = ETran_mm(s2->b1_t_b2_mm, truth.b1_t_b2_mm);
      const double geo = GeodesicError_deg(s2->b1_R_b2, truth.b1_R_b2);
      (advised ? runs.advised_e_tran_mm : runs.random_e_tran_mm).push_back(e_tran);
      (advised ? runs.advised_geodesic_deg : runs.random_geodesic_deg).push_back(geo);
    }
  }
  return runs;
}

}  // namespace handclasp::sim
