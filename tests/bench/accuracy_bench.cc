// accuracy_bench: Monte-Carlo accuracy of the estimators on simulated
// handclasp sets, one table row per (scenario, method), with the `paper`
// estimator as the in-run baseline.
//
//   accuracy_bench [--trials N] [--seed S] [--sigma-mm SIGMA]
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
#include <CLI/CLI.hpp>
#include <algorithm>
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

struct Options {
  int trials = 1000;
  std::uint64_t seed = 1;
  double sigma_mm = 3.7;
};

struct Section {
  std::string title;
  std::vector<Scenario> scenarios;
  std::vector<Method> methods;
  // The method whose median e_tran is the numerator of the ratio column.
  std::string baseline = "paper";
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

int PrintOutliers(const Options& options) {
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
    const OutlierRun r = RunOutlierExperiment(family, 12, 2, options.trials, options.seed ^ 101);
    const double clean = Median(r.clean_optimal.e_tran_mm);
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

void PrintCoverage(const Options& options) {
  const int trials = 5 * options.trials;
  std::printf(
      "== Interval coverage of optimal's 95%% intervals: %d sets cycling "
      "floor:floor, floor:ceiling,\n"
      "   floor:wall, general and general with a known tilt of 30 deg; random "
      "angles on the family, 6..20\n"
      "   random points, sigma uniform 0.5..5 mm per set (the a-priori rows "
      "pass that sigma as sigma_mm);\n"
      "   target 92..97%%. Minimal sets: %d sets each, residual scale.\n\n",
      trials, options.trials);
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
    }
    cells.push_back(CoverageCells("all", source, c.all));
  }
  for (const auto& [family, n] : {std::pair<Family, int>{Family::kGeneral, 3},
                                  std::pair<Family, int>{Family::kFloorFloor, 2}}) {
    const int k = family == Family::kGeneral ? 6 : 4;
    const Coverage c = RunSmallCoverage(family, n, options.trials, options.seed ^ 203);
    cells.push_back(CoverageCells(std::string(ModelName(family)) + ", " + std::to_string(n) +
                                      " points (3n-k = " + std::to_string(3 * n - k) + ")",
                                  "residuals", c));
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
    const TiltRuns r = RunTiltCase(c, kPriorSigma_deg, options.trials, options.seed ^ 401);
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
  const int trials = std::min(options.trials, 500);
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

int Run(const Options& options) {
  const auto sections = Sections(options);
  std::printf("accuracy_bench: Monte-Carlo accuracy of the handclasp estimators\n");
  std::printf(
      "  trials per scenario   %d (all estimators of a scenario see the same "
      "sets, in every section)\n",
      options.trials);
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
      const auto runs = RunTrials(scenario, section.methods, options.trials, scenario_seed);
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
  }
  failures += PrintOutliers(options);
  PrintCoverage(options);
  failures += PrintTilt(options);
  failures += PrintAdvice(options);
  return failures == 0 ? 0 : 1;
}

}  // namespace
}  // namespace handclasp::sim

int main(int argc, char** argv) {
  handclasp::sim::Options options;
  CLI::App app{"Monte-Carlo accuracy benchmark of the handclasp estimators"};
  app.add_option("--trials", options.trials, "trials per scenario")->check(CLI::PositiveNumber);
  app.add_option("--seed", options.seed, "random seed");
  app.add_option("--sigma-mm", options.sigma_mm, "tool-tip noise per coordinate per robot, mm")
      ->check(CLI::NonNegativeNumber);
  CLI11_PARSE(app, argc, argv);
  return handclasp::sim::Run(options);
}
