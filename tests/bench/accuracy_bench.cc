// accuracy_bench: Monte-Carlo accuracy of the estimators on simulated
// handclasp sets, one table row per (scenario, method), with the `paper`
// estimator as the in-run baseline.
//
//   accuracy_bench [--trials N] [--seed S] [--sigma-mm SIGMA]
//   accuracy_bench --check [--seed S] [--trials N]
//
// Rows are grouped into sections; each section is a list of scenarios and the
// methods to run on every one of them (all methods of a scenario see the
// same simulated sets). To add rows -- a robust estimator, outlier scenarios,
// models other than the true family -- add methods or a section in
// Sections(). Experiments that are not error statistics get their own tables
// after these, built on tests/sim/experiments.h: gross errors (robust vs
// optimal vs oracle, flagged points), interval coverage, the tilt prior off
// the nominal tilt, and next-point advice (at most 500 sets per family). The
// gross-error, coverage, tilt and advice tables use their own noise (3.7 mm,
// or 0.5..5 mm per set for coverage), not --sigma-mm.
//
// --check runs the same tables at a reduced size (CheckSizes(), seed 1) and
// then checks every headline figure the top README states (section
// "Benchmarks") against a bound: one PASS/FAIL line per figure, exit 1 when
// any fails. The bounds and their margins are at the end of this file
// (CheckFigures).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "core/estimator.h"
#include "tests/sim/experiments.h"
#include "tests/sim/simulation.h"

namespace handclasp::sim {
namespace {

// Trials per table. The full run (--trials N): N everywhere, the mixed
// coverage run 5 N sets, the advice table min(N, 500). --check: CheckSizes().
struct Sizes {
  int errors = 1000;        // paper/optimal sections and the literal 4-point one, per scenario
  int robust_clean = 1000;  // the clean robust/auto section, per scenario
  int gross = 1000;         // gross errors, per family
  int coverage = 1000;      // minimal sets per row; the mixed runs have 5x this
  int tilt = 1000;          // per tilt case
  int advice = 500;         // per family
};

Sizes FullSizes(int trials) {
  return {trials, trials, trials, trials, trials, std::min(trials, 500)};
}

struct Options {
  int trials = 1000;
  std::uint64_t seed = 1;
  double sigma_mm = 3.7;
  bool check = false;
  bool check_sizes = false;  // --check at CheckSizes() (no --trials)
  Sizes sizes;
};

struct Section {
  std::string title;
  std::vector<Scenario> scenarios;
  std::vector<Method> methods;
  // The method whose median e_tran is the numerator of the ratio column.
  std::string baseline = "paper";
  int trials = 0;    // per scenario
  std::string part;  // short name, for --check's timings
};

std::vector<Section> Sections(const Options& options) {
  Section main;
  main.title = "Gaussian tool-tip noise, truth on the declared family";
  for (Family family : AllFamilies()) {
    for (const LayoutSpec& layout :
         {TetrahedronLayout(), RandomBoxLayout(12), NearlyCoplanarLayout(12)}) {
      main.scenarios.push_back(StandardScenario(family, layout, options.sigma_mm));
    }
  }
  main.methods = {EstimatorMethod(EstimatorKind::kPaper), EstimatorMethod(EstimatorKind::kOptimal)};
  main.trials = options.sizes.errors;
  main.part = "paper/optimal";

  // The paper's procedure is 4 handclasps; what do more points buy?
  Section literal;
  literal.title =
      "The paper's literal 4-point procedure: the first 4 of the same 12 "
      "random points";
  for (Family family : AllFamilies()) {
    literal.scenarios.push_back(StandardScenario(family, RandomBoxLayout(12), options.sigma_mm));
  }
  literal.methods = {EstimatorMethod(EstimatorKind::kPaper, /*first_points=*/4),
                     EstimatorMethod(EstimatorKind::kPaper),
                     EstimatorMethod(EstimatorKind::kOptimal)};
  literal.baseline = literal.methods[0].name;
  literal.trials = options.sizes.errors;
  literal.part = "literal 4-point";

  // What robustness costs on clean data (the same sets as above).
  Section robust;
  robust.title =
      "Clean 12 random points: optimal, robust and auto (auto resolves to "
      "robust at 12 points)";
  for (Family family : AllFamilies()) {
    robust.scenarios.push_back(StandardScenario(family, RandomBoxLayout(12), options.sigma_mm));
  }
  robust.methods = {EstimatorMethod(EstimatorKind::kOptimal),
                    EstimatorMethod(EstimatorKind::kRobust), EstimatorMethod(EstimatorKind::kAuto)};
  robust.baseline = "optimal";
  robust.trials = options.sizes.robust_clean;
  robust.part = "robust on clean sets";
  return {main, literal, robust};
}

struct Row {
  std::string family;
  std::string layout;
  std::string method;
  int solved = 0;
  int refused = 0;
  int errors = 0;
  double e_tran_median = 0, e_tran_p95 = 0;
  double geo_median = 0, geo_p95 = 0;
  double ratio = 0;  // baseline median e_tran / this median e_tran
};

// What the tables printed, for --check (filled in every run).
struct Observed {
  std::vector<std::vector<Row>> sections;  // one per Sections() entry, in order
  struct Outliers {
    std::string family;
    double robust_median = 0, oracle_median = 0;  // e_tran, mm
    double bad_flagged = 0, good_flagged = 0;     // fractions
  };
  std::vector<Outliers> outliers;
  struct CoverageRow {
    std::string name;  // "residuals, all", "residuals, floor:floor, 2 points (3n-k = 2)", ...
    bool all = false;  // the pooled row of a mixed run
    int sets = 0;
    double translation = 0, rotation = 0;  // fractions
  };
  std::vector<CoverageRow> coverage;
  std::vector<std::pair<std::string, double>> seconds;  // run time per part
};

// The same scenario gets the same simulated sets in every section and every
// run with this seed, wherever it sits in the list: the seed mixes in the
// scenario's name (FNV-1a), not its position.
std::uint64_t ScenarioSeed(std::uint64_t seed, const Scenario& scenario) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : scenario.name) {
    h = (h ^ c) * 0x100000001b3ULL;
  }
  return TrialSeed(seed ^ h, 0);
}

std::string Fixed(double v, int decimals) {
  if (!std::isfinite(v)) return "-";
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, v);
  return buffer;
}

// A table of text cells: the first `text_columns` left-aligned, the rest
// right-aligned; a blank line where column 0 changes.
void PrintGrid(const std::vector<std::string>& header,
               const std::vector<std::vector<std::string>>& cells, std::size_t text_columns) {
  std::vector<std::size_t> width(header.size());
  for (std::size_t c = 0; c < header.size(); ++c) {
    width[c] = header[c].size();
    for (const auto& line : cells) width[c] = std::max(width[c], line[c].size());
  }
  auto print_line = [&](const std::vector<std::string>& line) {
    for (std::size_t c = 0; c < line.size(); ++c) {
      const int w = static_cast<int>(width[c]);
      if (c < text_columns) {
        std::printf("%-*s", w, line[c].c_str());
      } else {
        std::printf("%*s", w, line[c].c_str());
      }
      std::printf(c + 1 < line.size() ? "  " : "\n");
    }
  };
  print_line(header);
  std::size_t total = 0;
  for (std::size_t w : width) total += w + 2;
  std::printf("%s\n", std::string(total - 2, '-').c_str());
  for (std::size_t i = 0; i < cells.size(); ++i) {
    if (i > 0 && cells[i][0] != cells[i - 1][0]) std::printf("\n");
    print_line(cells[i]);
  }
}

std::string Percent(double fraction) { return Fixed(100.0 * fraction, 2); }

void PrintTable(const std::vector<Row>& rows, const std::string& baseline) {
  const std::vector<std::string> header = {"family",
                                           "layout",
                                           "estimator",
                                           "solved",
                                           "refused",
                                           "e_tran med [mm]",
                                           "e_tran p95 [mm]",
                                           "geodesic med [deg]",
                                           "geodesic p95 [deg]",
                                           baseline + "/this (med e_tran)"};
  std::vector<std::vector<std::string>> cells;
  cells.reserve(rows.size());
  for (const Row& r : rows) {
    cells.push_back({r.family, r.layout, r.method, std::to_string(r.solved),
                     std::to_string(r.refused), Fixed(r.e_tran_median, 2), Fixed(r.e_tran_p95, 2),
                     Fixed(r.geo_median, 4), Fixed(r.geo_p95, 4), Fixed(r.ratio, 2)});
  }
  PrintGrid(header, cells, 3);
}

// ---------------------------------------------------------------------------
// Experiments that are not plain error statistics (tests/sim/experiments.h).

int CountErrors(const MethodErrors& e, std::vector<std::string>& notes, const std::string& where) {
  if (e.errors == 0 && e.refused == 0) return 0;
  notes.push_back(where + ", " + e.method + ": " + std::to_string(e.errors) + " errors, " +
                  std::to_string(e.refused) + " refused, first: " + e.first_refusal);
  return e.errors;
}

int PrintOutliers(const Options& options, Observed& observed) {
  std::printf(
      "== Gross errors: 12 random points, 2 of them with a gross error of "
      "30..80 mm in a random direction\n"
      "   (in p1 or p2); oracle = optimal on the 10 true inliers; ratio = "
      "optimal on the same sets without\n"
      "   the gross errors / this (median e_tran); flagged = in "
      "Solution.outliers\n\n");
  const std::vector<std::string> header = {"family",
                                           "estimator",
                                           "solved",
                                           "e_tran med [mm]",
                                           "e_tran p95 [mm]",
                                           "geodesic med [deg]",
                                           "clean optimal/this (med e_tran)",
                                           "flagged bad [%]",
                                           "flagged good [%]"};
  std::vector<std::vector<std::string>> cells;
  std::vector<std::string> notes;
  int failures = 0;
  for (Family family : AllFamilies()) {
    const OutlierRun r =
        RunOutlierExperiment(family, 12, 2, options.sizes.gross, options.seed ^ 101,
                             /*with_clean_robust=*/false);
    const double clean = Median(r.clean_optimal.e_tran_mm);
    observed.outliers.push_back({std::string(ModelName(family)), Median(r.robust.e_tran_mm),
                                 Median(r.oracle.e_tran_mm), r.bad_flagged_fraction(),
                                 r.good_flagged_fraction()});
    for (const MethodErrors* e : {&r.clean_optimal, &r.optimal, &r.robust, &r.oracle}) {
      const bool robust = e == &r.robust;
      cells.push_back({std::string(ModelName(family)), e->method,
                       std::to_string(e->e_tran_mm.size()), Fixed(Median(e->e_tran_mm), 2),
                       Fixed(Percentile(e->e_tran_mm, 95), 2), Fixed(Median(e->geodesic_deg), 4),
                       Fixed(clean / Median(e->e_tran_mm), 3),
                       robust ? Percent(r.bad_flagged_fraction()) : "-",
                       robust ? Percent(r.good_flagged_fraction()) : "-"});
      failures += CountErrors(*e, notes, std::string(ModelName(family)));
    }
    if (r.auto_not_robust > 0) {
      notes.push_back(std::string(ModelName(family)) + ": auto did not " + "resolve to robust in " +
                      std::to_string(r.auto_not_robust) + " sets");
    }
  }
  PrintGrid(header, cells, 2);
  for (const auto& note : notes) std::printf("note: %s\n", note.c_str());
  std::printf("\n");
  return failures;
}

std::vector<std::string> CoverageCells(const std::string& what, const std::string& source,
                                       const Coverage& c) {
  return {source,
          what,
          std::to_string(c.sets),
          std::to_string(c.refused + c.errors + c.unavailable),
          Percent(c.translation()),
          Percent(c.rotation()),
          Fixed(Median(c.t_half_width_mm), 2),
          Fixed(Median(c.r_bound_deg), 3)};
}

void PrintCoverage(const Options& options, Observed& observed) {
  const int trials = 5 * options.sizes.coverage;
  std::printf(
      "== Interval coverage of optimal's 95%% intervals: %d sets cycling "
      "floor:floor, floor:ceiling,\n"
      "   floor:wall, general and general with a known tilt of 30 deg; random "
      "angles on the family, 6..20\n"
      "   random points, sigma uniform 0.5..5 mm per set (the a-priori rows "
      "pass that sigma as sigma_mm);\n"
      "   target 92..97%%. Minimal sets: %d sets each, residual scale.\n\n",
      trials, options.sizes.coverage);
  const std::vector<std::string> header = {"scale",
                                           "sets",
                                           "solved",
                                           "skipped",
                                           "t covered [%]",
                                           "rot covered [%]",
                                           "t half-width med [mm]",
                                           "rot bound med [deg]"};
  std::vector<std::vector<std::string>> cells;
  for (const bool apriori : {false, true}) {
    const std::string source = apriori ? "a-priori sigma" : "residuals";
    const MixedCoverage c = RunMixedCoverage(trials, apriori, options.seed ^ (apriori ? 202 : 201));
    for (int k = 0; k < kMixedKinds; ++k) {
      cells.push_back(CoverageCells(MixedKindName(k), source, c.per_kind[k]));
      observed.coverage.push_back({source + ", " + MixedKindName(k), false, c.per_kind[k].sets,
                                   c.per_kind[k].translation(), c.per_kind[k].rotation()});
    }
    cells.push_back(CoverageCells("all", source, c.all));
    observed.coverage.push_back(
        {source + ", all", true, c.all.sets, c.all.translation(), c.all.rotation()});
  }
  for (const auto& [family, n] : {std::pair<Family, int>{Family::kGeneral, 3},
                                  std::pair<Family, int>{Family::kFloorFloor, 2}}) {
    const int k = family == Family::kGeneral ? 6 : 4;
    const Coverage c = RunSmallCoverage(family, n, options.sizes.coverage, options.seed ^ 203);
    const std::string what = std::string(ModelName(family)) + ", " + std::to_string(n) +
                             " points (3n-k = " + std::to_string(3 * n - k) + ")";
    cells.push_back(CoverageCells(what, "residuals", c));
    observed.coverage.push_back(
        {"residuals, " + what, false, c.sets, c.translation(), c.rotation()});
  }
  PrintGrid(header, cells, 2);
  std::printf("\n");
}

int PrintTilt(const Options& options) {
  constexpr double kPriorSigma_deg = 0.2;
  std::printf(
      "== Tilt off nominal: 12 random points, 3.7 mm; hard = the declared "
      "family, prior = tilt_sigma_deg %.1f,\n"
      "   free = general; floor:wall 0.126 deg off is the paper's wall robot "
      "(89.874 deg)\n\n",
      kPriorSigma_deg);
  const std::vector<std::string> header = {"family",
                                           "tilt off [deg]",
                                           "fit",
                                           "e_tran med [mm]",
                                           "e_tran mean [mm]",
                                           "geodesic med [deg]",
                                           "geodesic mean [deg]",
                                           "hard/this (med e_tran)"};
  std::vector<std::vector<std::string>> cells;
  std::vector<std::string> notes;
  int failures = 0;
  for (const TiltCase& c :
       {TiltCase{Family::kFloorWall, 0.126}, TiltCase{Family::kFloorWall, 0.3},
        TiltCase{Family::kFloorFloor, 0.2}, TiltCase{Family::kFloorFloor, 0.3}}) {
    const TiltRuns r = RunTiltCase(c, kPriorSigma_deg, options.sizes.tilt, options.seed ^ 401);
    const double hard = Median(r.hard.e_tran_mm);
    for (const MethodErrors* e : {&r.hard, &r.prior, &r.free}) {
      cells.push_back({std::string(ModelName(c.family)), Fixed(c.off_deg, 3), e->method,
                       Fixed(Median(e->e_tran_mm), 2), Fixed(Mean(e->e_tran_mm), 2),
                       Fixed(Median(e->geodesic_deg), 4), Fixed(Mean(e->geodesic_deg), 4),
                       Fixed(hard / Median(e->e_tran_mm), 3)});
      failures += CountErrors(*e, notes, std::string(ModelName(c.family)));
    }
  }
  PrintGrid(header, cells, 3);
  for (const auto& note : notes) std::printf("note: %s\n", note.c_str());
  std::printf("\n");
  return failures;
}

int PrintAdvice(const Options& options) {
  const int trials = options.sizes.advice;
  std::printf(
      "== Next-point advice: %d sets per family; 5 random points in a corner "
      "quarter of the 1200 x 1200 x 700 mm\n"
      "   box (x and y below its centre), then 3 more: advised (Advise, "
      "workspace = the full box) or uniform\n"
      "   in the box; measured with 3.7 mm noise, re-solved with optimal; "
      "ratio = advised / random (mean)\n\n",
      trials);
  const std::vector<std::string> header = {"family",
                                           "e_tran mean advised [mm]",
                                           "e_tran mean random [mm]",
                                           "ratio",
                                           "e_tran med advised/random [mm]",
                                           "geodesic mean advised [deg]",
                                           "geodesic mean random [deg]",
                                           "ratio ",
                                           "failed"};
  std::vector<std::vector<std::string>> cells;
  std::vector<std::string> notes;
  for (Family family : {Family::kFloorFloor, Family::kFloorWall, Family::kGeneral}) {
    const AdviceRuns r = RunAdviceExperiment(family, 5, 3, trials, options.seed ^ 501);
    const double ta = Mean(r.advised_e_tran_mm), tr = Mean(r.random_e_tran_mm);
    const double ga = Mean(r.advised_geodesic_deg), gr = Mean(r.random_geodesic_deg);
    cells.push_back(
        {std::string(ModelName(family)), Fixed(ta, 2), Fixed(tr, 2), Fixed(ta / tr, 3),
         Fixed(Median(r.advised_e_tran_mm), 2) + " / " + Fixed(Median(r.random_e_tran_mm), 2),
         Fixed(ga, 4), Fixed(gr, 4), Fixed(ga / gr, 3), std::to_string(r.failed)});
    if (r.failed > 0) {
      notes.push_back(std::string(ModelName(family)) + ": first failure: " + r.first_failure);
    }
  }
  PrintGrid(header, cells, 1);
  for (const auto& note : notes) std::printf("note: %s\n", note.c_str());
  std::printf("\n");
  return 0;
}

int CheckFigures(const Options& options, const Observed& observed);

int Run(const Options& options) {
  const auto sections = Sections(options);
  Observed observed;
  using Clock = std::chrono::steady_clock;
  auto part_start = Clock::now();
  auto end_part = [&](const std::string& part) {
    const auto now = Clock::now();
    observed.seconds.emplace_back(part, std::chrono::duration<double>(now - part_start).count());
    part_start = now;
  };
  std::printf("accuracy_bench: Monte-Carlo accuracy of the handclasp estimators\n");
  if (options.check) {
    const Sizes& z = options.sizes;
    std::printf(
        "  mode                  --check: the README's headline figures against bounds\n"
        "  trials                %d per scenario in the paper/optimal sections, %d in the robust\n"
        "                        one, %d per family with gross errors, %d x 5 mixed and %d "
        "minimal\n"
        "                        coverage sets, %d per tilt case, %d advice sets per family\n"
        "                        (all estimators of a scenario see the same sets)\n",
        z.errors, z.robust_clean, z.gross, z.coverage, z.coverage, z.tilt, z.advice);
  } else {
    std::printf(
        "  trials per scenario   %d (all estimators of a scenario see the same "
        "sets, in every section)\n",
        options.trials);
  }
  std::printf("  seed                  %llu\n", static_cast<unsigned long long>(options.seed));
  std::printf(
      "  tool-tip noise        Gaussian, sigma %.3g mm per coordinate per "
      "robot\n",
      options.sigma_mm);
  std::printf(
      "  truth                 paper Table 1 poses projected onto the nominal "
      "family;\n"
      "                        general: uniform random rotation per trial, t = "
      "(1400, 600, 900) mm\n");
  std::printf(
      "  workspace             centred above the midpoint of the base origins, "
      "z = 650 mm in robot 1's frame\n");
  std::printf(
      "  layouts               tetrahedron: regular, 1000 mm edges, z "
      "296..1004 mm;\n"
      "                        random: uniform in a 1200 x 1200 x 700 mm box;\n"
      "                        nearly coplanar: 1200 x 1200 mm square, normal "
      "tilted up to 90 deg,\n"
      "                        out-of-plane spread 3 mm std\n");
  std::printf(
      "  metrics               e_tran = inf-norm of the translation error (eq. "
      "34); geodesic rotation error;\n"
      "                        med = median, p95 = 95th percentile over solved "
      "trials; refused =\n"
      "                        FAILED_PRECONDITION (e.g. degenerate "
      "geometry)\n\n");

  int failures = 0;
  for (const Section& section : sections) {
    std::printf("== %s\n\n", section.title.c_str());
    std::vector<Row> rows;
    std::vector<std::string> notes;
    for (std::size_t k = 0; k < section.scenarios.size(); ++k) {
      const Scenario& scenario = section.scenarios[k];
      const std::uint64_t scenario_seed = ScenarioSeed(options.seed, scenario);
      const auto runs = RunTrials(scenario, section.methods, section.trials, scenario_seed);
      double baseline_median = std::nan("");
      for (const auto& run : runs) {
        if (run.method == section.baseline) {
          baseline_median = Median(run.e_tran_mm);
        }
      }
      for (const auto& run : runs) {
        Row row;
        row.family = std::string(ModelName(scenario.family));
        row.layout = LayoutName(scenario.layout);
        row.method = run.method;
        row.solved = static_cast<int>(run.e_tran_mm.size());
        row.refused = run.refused;
        row.errors = run.errors;
        row.e_tran_median = Median(run.e_tran_mm);
        row.e_tran_p95 = Percentile(run.e_tran_mm, 95.0);
        row.geo_median = Median(run.geodesic_deg);
        row.geo_p95 = Percentile(run.geodesic_deg, 95.0);
        row.ratio = baseline_median / row.e_tran_median;
        rows.push_back(row);
        if (run.errors > 0) {
          ++failures;
          notes.push_back(row.family + ", " + row.layout + ", " + run.method + ": " +
                          std::to_string(run.errors) +
                          " unexpected errors, first: " + run.first_refusal);
        } else if (run.refused > 0) {
          notes.push_back(row.family + ", " + row.layout + ", " + run.method +
                          ": first refusal: " + run.first_refusal);
        }
      }
    }
    PrintTable(rows, section.baseline);
    for (const auto& note : notes) std::printf("note: %s\n", note.c_str());
    std::printf("\n");
    observed.sections.push_back(rows);
    end_part(section.part);
  }
  failures += PrintOutliers(options, observed);
  end_part("gross errors");
  PrintCoverage(options, observed);
  end_part("interval coverage");
  failures += PrintTilt(options);
  end_part("tilt off nominal");
  failures += PrintAdvice(options);
  end_part("next-point advice");
  if (options.check) {
    if (failures > 0) {
      std::printf("FAIL %d unexpected solver errors (see the notes above)\n", failures);
    }
    failures += CheckFigures(options, observed);
  }
  return failures == 0 ? 0 : 1;
}

// ---------------------------------------------------------------------------
// --check: the README's headline figures (section "Benchmarks", 1000 trials,
// 3.7 mm) against bounds at the reduced size.

// The reduced sizes: about 50 s alone on the 2-core development machine,
// 60-90 s next to other builds. The paper/optimal sections cost about 4 s
// per 1000 trials, so they run 4x the README's 1000 (their ratios are the
// noisiest figures); the gross-error table costs about 20 s per 1000 and
// runs the README's 1000; the clean robust section (no README figure) 100.
Sizes CheckSizes() {
  Sizes z;
  z.errors = 4000;
  z.robust_clean = 100;
  z.gross = 1000;
  z.coverage = 1000;  // 5000 mixed sets, 1000 minimal sets per row
  z.tilt = 300;       // no README figure
  z.advice = 200;     // no README figure
  return z;
}

// The bounds. Each is set from the Monte-Carlo spread at these sizes:
// `accuracy_bench --check --seed S` for S = 1..10 (each seed draws fresh
// sets; a code change that reorders the random draws moves a figure by about
// as much as a new seed). Floors sit just below the lowest of the 10 seeds,
// ceilings just above the highest, close to the README's figure. "obs"
// below: min-max over the 10 seeds.
//
// optimal/paper, 12 random points (README 1.05-1.22x at seed 1, 1000
// trials): every family >= 1.03 (obs 1.04-1.16, lowest floor:ceiling 1.04,
// floor:floor 1.05); the best family >= 1.12 (obs 1.14-1.16). The README's
// top, 1.22x, is general at seed 1: over 20 seeds at 1000 trials it is
// 1.09-1.22 (best family 1.11-1.25), at 4000 trials 1.14-1.16.
constexpr double kPaperRandomFloor = 1.03, kPaperRandomTop = 1.12;
// optimal/paper (first 4), 12 random points (README 3.5-4.9x): every family
// >= 3.35 (obs 3.41-4.92; floor:floor and floor:ceiling 3.41-3.66); the best
// >= 4.5 (obs 4.58-4.92).
constexpr double kLiteralFloor = 3.35, kLiteralTop = 4.5;
// optimal/paper, 12 nearly coplanar points (README 31-41x): every family >=
// 29.5 (obs 30.1-40.9; floor:floor and floor:ceiling 30.1-33.0); the best
// >= 38.5 (obs 39.2-40.9; seed 1 at 1000 trials has 41.1).
constexpr double kCoplanarFloor = 29.5, kCoplanarTop = 38.5;
// Gross errors (README: robust within 1-3% of the oracle, flags 99% of the
// bad points and under 1% of the good ones). robust/oracle median e_tran is
// a ratio of two medians on 1000 sets and moves by a few % from seed to
// seed; obs here over seeds 1-12: each family <= 1.06 (obs 0.999-1.053; at
// 500 trials the mean over the families reached 1.042, hence 1000), and
// their mean <= 1.04 (obs 1.008-1.031). Bad points flagged >= 98.5% (obs
// 98.8-99.6); good points flagged <= 1.0%, the README's own figure (obs
// 0.27-0.91, about 3 seed-to-seed standard deviations below it).
constexpr double kRobustVsOracleCeiling = 1.06, kRobustVsOracleMeanCeiling = 1.04;
constexpr double kBadFlaggedFloor_percent = 98.5;
constexpr double kGoodFlaggedCeiling_percent = 1.0;
// Coverage (README: 95%, target 92-97%, down to 3n - k = 2). Each row of
// 1000 sets (binomial std 0.7%) in [92, 97.5] (obs 93.3-96.9 over the 28
// rows; the 0.5 over the README's 97 keeps a 3.5-sigma draw of an exact 95%
// from failing); the pooled rows of 5000 sets in [94, 96] (obs 94.4-95.5).
constexpr double kCoveragePooledLow_percent = 94, kCoveragePooledHigh_percent = 96;
constexpr double kCoverageRowLow_percent = 92, kCoverageRowHigh_percent = 97.5;

// PASS/FAIL lines, one per figure.
class Checker {
 public:
  // A figure the README states as a floor ("beats by 1.05-1.22x", "99%").
  void AtLeast(const std::string& figure, double value, double bound, int decimals,
               const std::string& readme) {
    Report(value >= bound, figure, Shown(value, bound, decimals),
           (value >= bound ? ">= " : "< ") + Fixed(bound, decimals), readme);
  }
  // A figure the README states as a ceiling ("within 3%", "under 1%").
  void AtMost(const std::string& figure, double value, double bound, int decimals,
              const std::string& readme) {
    Report(value <= bound, figure, Shown(value, bound, decimals),
           (value <= bound ? "<= " : "> ") + Fixed(bound, decimals), readme);
  }
  // A figure the README states as a band (coverage).
  void Within(const std::string& figure, double value, double lo, double hi, int decimals,
              const std::string& readme) {
    const bool pass = value >= lo && value <= hi;
    const std::string band = "[" + Fixed(lo, decimals) + ", " + Fixed(hi, decimals) + "]";
    Report(pass, figure, Shown(value, value < lo ? lo : hi, decimals),
           (pass ? "in " : "outside ") + band, readme);
  }
  int checked() const { return checked_; }
  const std::vector<std::string>& failures() const { return failures_; }

 private:
  // The value with enough decimals to differ from the bound (1.0604 > 1.060,
  // not 1.060 > 1.060).
  static std::string Shown(double value, double bound, int decimals) {
    int d = decimals;
    while (d < decimals + 3 && value != bound && Fixed(value, d) == Fixed(bound, d)) ++d;
    return Fixed(value, d);
  }
  void Report(bool pass, const std::string& figure, const std::string& value,
              const std::string& relation, const std::string& readme) {
    ++checked_;
    const std::string line = figure + ": " + value + " " + relation + " (README: " + readme + ")";
    std::printf("%s %s\n", pass ? "PASS" : "FAIL", line.c_str());
    if (!pass) failures_.push_back(line);
  }
  int checked_ = 0;
  std::vector<std::string> failures_;
};

const Row* FindRow(const std::vector<Row>& rows, const std::string& family,
                   const std::string& layout, const std::string& method) {
  for (const Row& r : rows) {
    if (r.family == family && r.layout == layout && r.method == method) return &r;
  }
  return nullptr;
}

// One README range "lo-hi x" of a ratio over the four families: every
// family's ratio >= floor, and the best family's >= top (the README's top
// end, minus a margin), so that both ends of the range are checked.
void CheckRatioRange(Checker& checker, const std::vector<Row>& rows, const std::string& figure,
                     const std::string& layout, const std::string& layout_short,
                     const std::string& method, double floor, double top,
                     const std::string& readme) {
  double best = std::nan("");
  for (Family family : AllFamilies()) {
    const std::string name(ModelName(family));
    const Row* row = FindRow(rows, name, layout, method);
    const double ratio = row != nullptr ? row->ratio : std::nan("");
    if (!(best >= ratio)) best = ratio;
    checker.AtLeast(figure + " " + name + " " + layout_short, ratio, floor, 2, readme);
  }
  checker.AtLeast(figure + " best family " + layout_short, best, top, 2, readme);
}

int CheckFigures(const Options& options, const Observed& observed) {
  std::printf(
      "== Checks: the README's headline figures (1000 trials) at the sizes above, seed %llu\n\n",
      static_cast<unsigned long long>(options.seed));
  if (!options.check_sizes) {
    std::printf("note: the bounds below are set for the default --check sizes, not these\n\n");
  }
  Checker checker;
  const std::string random12 = LayoutName(RandomBoxLayout(12));
  const std::string coplanar12 = LayoutName(NearlyCoplanarLayout(12));
  const auto& main = observed.sections.at(0);
  const auto& literal = observed.sections.at(1);

  CheckRatioRange(checker, main, "optimal/paper median e_tran ratio", random12, "random12",
                  "optimal", kPaperRandomFloor, kPaperRandomTop, "1.05-1.22x");
  CheckRatioRange(checker, literal, "optimal/paper (first 4) median e_tran ratio", random12,
                  "random12", "optimal", kLiteralFloor, kLiteralTop, "3.5-4.9x");
  CheckRatioRange(checker, main, "optimal/paper median e_tran ratio", coplanar12, "coplanar12",
                  "optimal", kCoplanarFloor, kCoplanarTop, "31-41x");

  double robust_vs_oracle_sum = 0;
  for (const Observed::Outliers& o : observed.outliers) {
    const std::string where = " " + o.family + " 2 gross in 12";
    robust_vs_oracle_sum += o.robust_median / o.oracle_median;
    checker.AtMost("robust/oracle median e_tran" + where, o.robust_median / o.oracle_median,
                   kRobustVsOracleCeiling, 3, "within 1-3% of the oracle, 1.01-1.03");
    checker.AtLeast("robust flags bad points [%]" + where, 100 * o.bad_flagged,
                    kBadFlaggedFloor_percent, 2, "99%");
    checker.AtMost("robust flags good points [%]" + where, 100 * o.good_flagged,
                   kGoodFlaggedCeiling_percent, 2, "under 1%");
  }
  checker.AtMost("robust/oracle median e_tran, mean over the families, 2 gross in 12",
                 observed.outliers.empty()
                     ? std::nan("")
                     : robust_vs_oracle_sum / static_cast<double>(observed.outliers.size()),
                 kRobustVsOracleMeanCeiling, 3, "within 1-3% of the oracle, 1.01-1.03");

  for (const Observed::CoverageRow& c : observed.coverage) {
    const double lo = c.all ? kCoveragePooledLow_percent : kCoverageRowLow_percent;
    const double hi = c.all ? kCoveragePooledHigh_percent : kCoverageRowHigh_percent;
    const std::string readme = "95%, target 92-97%";
    checker.Within("t coverage [%] " + c.name, 100 * c.translation, lo, hi, 2, readme);
    checker.Within("rot coverage [%] " + c.name, 100 * c.rotation, lo, hi, 2, readme);
  }

  std::printf(
      "\nnot checked: the tilt-prior and next-point-advice tables (the README states no figure "
      "from them;\ntests/sim/quality_test.cc checks their direction)\n");
  double total = 0;
  std::printf("\ntime per part:");
  for (const auto& [part, seconds] : observed.seconds) {
    std::printf(" %.1f s (%s);", seconds, part.c_str());
    total += seconds;
  }
  std::printf(" total %.1f s\n\n", total);
  const auto& failures = checker.failures();
  std::printf("%d figures checked, %zu failed%s\n", checker.checked(), failures.size(),
              failures.empty() ? "" : ":");
  for (const auto& line : failures) std::printf("FAIL %s\n", line.c_str());
  return static_cast<int>(failures.size());
}

}  // namespace
}  // namespace handclasp::sim

int main(int argc, char** argv) try {
  handclasp::sim::Options options;
  CLI::App app{"Monte-Carlo accuracy benchmark of the handclasp estimators"};
  CLI::Option* trials =
      app.add_option("--trials", options.trials, "trials per scenario")->check(CLI::PositiveNumber);
  app.add_option("--seed", options.seed, "random seed");
  app.add_option("--sigma-mm", options.sigma_mm, "tool-tip noise per coordinate per robot, mm")
      ->check(CLI::NonNegativeNumber);
  app.add_flag("--check", options.check,
               "check the README's headline figures at a reduced size (exit 1 on a failure)");
  CLI11_PARSE(app, argc, argv);
  options.sizes = handclasp::sim::FullSizes(options.trials);
  if (options.check) {
    options.check_sizes = trials->count() == 0;
    if (options.sigma_mm != 3.7) {
      std::fprintf(stderr, "--check: the README's figures are at --sigma-mm 3.7\n");
      return 2;
    }
    if (options.check_sizes) options.sizes = handclasp::sim::CheckSizes();
  }
  return handclasp::sim::Run(options);
} catch (const std::exception& e) {
  std::fprintf(stderr, "accuracy_bench: %s\n", e.what());
  return 1;
}
