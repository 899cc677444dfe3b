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
// Sections(). Experiments that are not error statistics (interval coverage,
// next-point advice) get their own table printed after this one, built on
// sim::ForEachTrial.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "core/estimator.h"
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
      main.scenarios.push_back(
          StandardScenario(family, layout, options.sigma_mm));
    }
  }
  main.methods = {EstimatorMethod(EstimatorKind::kPaper),
                  EstimatorMethod(EstimatorKind::kOptimal)};

  // The paper's procedure is 4 handclasps; what do more points buy?
  Section literal;
  literal.title =
      "The paper's literal 4-point procedure: the first 4 of the same 12 "
      "random points";
  for (Family family : AllFamilies()) {
    literal.scenarios.push_back(
        StandardScenario(family, RandomBoxLayout(12), options.sigma_mm));
  }
  literal.methods = {EstimatorMethod(EstimatorKind::kPaper, /*first_points=*/4),
                     EstimatorMethod(EstimatorKind::kPaper),
                     EstimatorMethod(EstimatorKind::kOptimal)};
  literal.baseline = literal.methods[0].name;
  return {main, literal};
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
                     std::to_string(r.refused), Fixed(r.e_tran_median, 2),
                     Fixed(r.e_tran_p95, 2), Fixed(r.geo_median, 4),
                     Fixed(r.geo_p95, 4), Fixed(r.ratio, 2)});
  }
  std::vector<std::size_t> width(header.size());
  for (std::size_t c = 0; c < header.size(); ++c) {
    width[c] = header[c].size();
    for (const auto& line : cells)
      width[c] = std::max(width[c], line[c].size());
  }
  // Text columns left-aligned, numbers right-aligned.
  auto print_line = [&](const std::vector<std::string>& line) {
    for (std::size_t c = 0; c < line.size(); ++c) {
      const int w = static_cast<int>(width[c]);
      if (c < 3) {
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
    if (i > 0 && rows[i].family != rows[i - 1].family) std::printf("\n");
    print_line(cells[i]);
  }
}

int Run(const Options& options) {
  const auto sections = Sections(options);
  std::printf(
      "accuracy_bench: Monte-Carlo accuracy of the handclasp estimators\n");
  std::printf(
      "  trials per scenario   %d (all estimators of a scenario see the same "
      "sets, in every section)\n",
      options.trials);
  std::printf("  seed                  %llu\n",
              static_cast<unsigned long long>(options.seed));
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
      const auto runs =
          RunTrials(scenario, section.methods, options.trials, scenario_seed);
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
          notes.push_back(row.family + ", " + row.layout + ", " + run.method +
                          ": " + std::to_string(run.errors) +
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
  return failures == 0 ? 0 : 1;
}

}  // namespace
}  // namespace handclasp::sim

int main(int argc, char** argv) {
  handclasp::sim::Options options;
  CLI::App app{"Monte-Carlo accuracy benchmark of the handclasp estimators"};
  app.add_option("--trials", options.trials, "trials per scenario")
      ->check(CLI::PositiveNumber);
  app.add_option("--seed", options.seed, "random seed");
  app.add_option("--sigma-mm", options.sigma_mm,
                 "tool-tip noise per coordinate per robot, mm")
      ->check(CLI::NonNegativeNumber);
  CLI11_PARSE(app, argc, argv);
  return handclasp::sim::Run(options);
}
