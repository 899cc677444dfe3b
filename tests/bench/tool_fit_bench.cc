// tool_fit_bench: the base frame estimated together with the tool offsets
// (core/tool_fit.h) against the base-only fit with the nominal offsets, on
// simulated handclasps with flange poses (tests/sim/tool_simulation.h).
//
//   tool_fit_bench [--trials N] [--seed S]
//   tool_fit_bench --check
//
// Per cell (family, orientation spread, TCP error; flange noise 0.3 mm, 12
// handclasps unless a table says otherwise) the three ways to solve see the
// same simulated sets:
//   nominal  base-only optimal fit on the tips of the nominal offsets (the
//            baseline: what handclasp did before);
//   free     both offsets estimated without a prior;
//   prior    both offsets estimated with a prior at the nominal value whose
//            standard deviation is what the operator knows of the TCPs: the
//            cell's TCP error per axis (tcp / sqrt(3)), at least 0.1 mm.
// Tables:
//   1. median translation error (mm) of the three over spread x TCP error,
//      per family, and the tool offsets' median error (free);
//   2. efficiency: RMS translation error of `free` against the Cramer-Rao
//      bound of the joint model (computed in tests/sim, not by the solver),
//      per family and noise level 0.1 / 0.3 / 0.5 mm, 12 and 20 handclasps;
//   3. degenerate orientation sets (robot 1 turning about one flange axis
//      only, or not at all): how often the solution flags it;
//   4. time per joint solve against the base-only solve (ratio).
// --check runs a reduced grid (200 sets per cell, seed 1) and checks the targets:
//   free within 1.05x of the CRB (RMS over the sets, at 400 sets per row, a
//   Monte-Carlo error of ~2.5%); at 2 mm TCP error and >= 30 deg spread the
//   median translation error of `free` at least 2.5x lower than `nominal`;
//   `prior` never more than 5% worse than the better of the other two in any
//   cell; degenerate sets flagged in 100% of cases. Exit 1 when any fails.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "core/tool_fit.h"
#include "tests/sim/simulation.h"
#include "tests/sim/tool_simulation.h"

namespace handclasp::sim {
namespace {

enum Way { kNominal = 0, kFree = 1, kPrior = 2 };
constexpr const char* kWayNames[3] = {"nominal", "free", "prior"};

// The prior's standard deviation per axis as a multiple of the cell's TCP
// error (--prior-factor; 1/sqrt(3): the RMS per axis of an error of that size
// in a random direction).
double g_prior_factor = 0.57735026918962576;

StatusOr<Solution> SolveWay(const ToolTrial& trial, Way way, double tcp_error_mm,
                            EstimatorKind kind = EstimatorKind::kOptimal) {
  ToolProblem p;
  p.poses = trial.poses;
  p.model = trial.model;
  for (int k = 0; k < 2; ++k) {
    p.tools[k].nominal_mm = trial.nominal_tool_mm[k];
    p.tools[k].estimate = way != kNominal;
    if (way == kPrior) {
      p.tools[k].prior_sigma_mm = std::max(0.1 / std::sqrt(3.0), g_prior_factor * tcp_error_mm);
    }
  }
  return SolveWithTools(p, kind);
}

struct Cell {
  std::vector<double> t_err[3];
  std::vector<double> tool_err_free;
  int failures = 0;
};

Cell RunCell(const ToolScenario& s, int trials, std::uint64_t seed) {
  Cell c;
  for (int i = 0; i < trials; ++i) {
    std::mt19937_64 rng(TrialSeed(seed, i));
    const ToolTrial trial = MakeToolTrial(s, rng);
    for (int w = 0; w < 3; ++w) {
      auto sol = SolveWay(trial, static_cast<Way>(w), s.tcp_error_mm);
      if (!sol.ok()) {
        ++c.failures;
        continue;
      }
      c.t_err[w].push_back(TranslationError_mm(trial, *sol));
      if (w == kFree) c.tool_err_free.push_back(ToolError_mm(trial, *sol, 0));
    }
  }
  return c;
}

class Checks {
 public:
  void AtMost(const std::string& what, double value, double bound) {
    Report(what, value, bound, value <= bound, "<=");
  }
  void AtLeast(const std::string& what, double value, double bound) {
    Report(what, value, bound, value >= bound, ">=");
  }
  int Finish() const {
    std::printf("\n%d figures checked, %d failed%s\n", checked_, failed_, failed_ ? "" : ": PASS");
    return failed_ ? 1 : 0;
  }

 private:
  void Report(const std::string& what, double value, double bound, bool ok, const char* op) {
    ++checked_;
    failed_ += ok ? 0 : 1;
    std::printf("%s  %-72s %.3f %s %.3f\n", ok ? "PASS" : "FAIL", what.c_str(), value, op, bound);
  }
  int checked_ = 0, failed_ = 0;
};

std::string FamilyText(Family f) { return std::string(ModelName(f)); }

double Rms(const std::vector<double>& v) {
  double sq = 0;
  for (double x : v) sq += x * x;
  return v.empty() ? NAN : std::sqrt(sq / static_cast<double>(v.size()));
}

int Run(int trials, std::uint64_t seed, bool check) {
  Checks checks;
  const std::vector<double> spreads =
      check ? std::vector<double>{5, 30, 45} : std::vector<double>{5, 15, 30, 45};
  const std::vector<double> tcps =
      check ? std::vector<double>{0, 2, 3} : std::vector<double>{0, 1, 2, 3};
  std::printf(
      "1. Median translation error, mm (12 handclasps, flange noise 0.3 mm, %d sets per "
      "cell; same sets for the three)\n\n",
      trials);
  std::printf("%-14s %6s %6s %9s %9s %9s %12s %12s %14s\n", "family", "spread", "tcp", "nominal",
              "free", "prior", "nominal/free", "tool1 (free)", "prior/best rms");
  for (Family f : AllFamilies()) {
    for (double spread : spreads) {
      for (double tcp : tcps) {
        ToolScenario s;
        s.family = f;
        s.spread_deg = spread;
        s.tcp_error_mm = tcp;
        const Cell c = RunCell(s, trials, seed);
        const double m[3] = {Median(c.t_err[0]), Median(c.t_err[1]), Median(c.t_err[2])};
        const double rms[3] = {Rms(c.t_err[0]), Rms(c.t_err[1]), Rms(c.t_err[2])};
        std::printf("%-14s %6.0f %6.1f %9.3f %9.3f %9.3f %12.2f %12.3f %14.3f%s\n",
                    FamilyText(f).c_str(), spread, tcp, m[0], m[1], m[2], m[0] / m[1],
                    Median(c.tool_err_free), rms[2] / std::min(rms[0], rms[1]),
                    c.failures ? "  (failures!)" : "");
        const std::string cell = FamilyText(f) + " spread " +
                                 std::to_string(static_cast<int>(spread)) + " deg tcp " +
                                 std::to_string(tcp).substr(0, 3) + " mm";
        if (check) {
          checks.AtMost("solver failures, " + cell, c.failures, 0);
          if (tcp == 2 && spread >= 30) {
            checks.AtLeast("nominal / free median translation error, " + cell, m[0] / m[1], 2.5);
          }
          checks.AtMost("prior / min(nominal, free) median error, " + cell,
                        m[2] / std::min(m[0], m[1]), 1.05);
        }
      }
    }
  }

  std::printf(
      "\n2. Efficiency of the joint fit (both offsets free): RMS translation error / "
      "sqrt(mean CRB), spread 30 deg, TCP error 2 mm\n\n");
  std::printf("%-14s %6s %6s %12s %12s %8s\n", "family", "points", "noise", "RMS mm", "CRB mm",
              "ratio");
  const int crb_trials = check ? 400 : std::max(trials, 1000);
  for (Family f : AllFamilies()) {
    for (int n : {12, 20}) {
      for (double noise : {0.1, 0.3, 0.5}) {
        if (check && noise != 0.3 && n != 12) continue;
        ToolScenario s;
        s.family = f;
        s.points = n;
        s.noise_mm = noise;
        double sq = 0, crb = 0;
        int solved = 0;
        for (int i = 0; i < crb_trials; ++i) {
          std::mt19937_64 rng(TrialSeed(seed + 7 + static_cast<std::uint64_t>(noise * 10) + n, i));
          const ToolTrial trial = MakeToolTrial(s, rng);
          auto sol = SolveWay(trial, kFree, s.tcp_error_mm);
          if (!sol.ok()) continue;
          const double e = TranslationError_mm(trial, *sol);
          sq += e * e;
          crb += TranslationCrb_mm2(trial, true, true, noise);
          ++solved;
        }
        const double rms = std::sqrt(sq / solved), bound = std::sqrt(crb / solved);
        std::printf("%-14s %6d %6.1f %12.4f %12.4f %8.3f\n", FamilyText(f).c_str(), n, noise, rms,
                    bound, rms / bound);
        if (check) {
          checks.AtMost("free RMS / CRB, " + FamilyText(f) + " n " + std::to_string(n) + " noise " +
                            std::to_string(noise).substr(0, 3),
                        rms / bound, 1.05);
        }
      }
    }
  }

  std::printf("\n3. Degenerate orientation sets of robot 1 (robot 2 spread 30 deg): flagged\n\n");
  std::printf("%-14s %-12s %8s %8s\n", "family", "set", "sets", "flagged");
  const int degenerate_trials = check ? 50 : trials;
  for (Family f : AllFamilies()) {
    for (OrientationSet o : {OrientationSet::kSharedAxis, OrientationSet::kIdentical}) {
      ToolScenario s;
      s.family = f;
      s.orientations = o;
      int flagged = 0, sets = 0;
      for (int i = 0; i < degenerate_trials; ++i) {
        std::mt19937_64 rng(TrialSeed(seed + 11, i));
        const ToolTrial trial = MakeToolTrial(s, rng);
        auto sol = SolveWay(trial, kFree, s.tcp_error_mm);
        ++sets;
        if (!sol.ok()) continue;
        bool hit = false;
        for (const auto& d : sol->tools.at(0).directions) {
          hit = hit || d.observability != Observability::kGood;
        }
        bool said = false;
        for (const auto& w : sol->warnings) {
          said = said || (w.find("robot 1") != std::string::npos &&
                          (w.find("not observable") != std::string::npos ||
                           w.find("nearly the same") != std::string::npos));
        }
        flagged += hit && said ? 1 : 0;
      }
      const char* name = o == OrientationSet::kSharedAxis ? "shared axis" : "identical";
      std::printf("%-14s %-12s %8d %8d\n", FamilyText(f).c_str(), name, sets, flagged);
      if (check) {
        checks.AtLeast(std::string("flagged fraction, ") + name + ", " + FamilyText(f),
                       static_cast<double>(flagged) / sets, 1.0);
      }
    }
  }

  std::printf(
      "\n4. Time per solve (12 handclasps, spread 30 deg), joint (both free) / base-only\n\n");
  std::printf("%-14s %12s %12s %8s\n", "family", "base us", "joint us", "ratio");
  for (Family f : AllFamilies()) {
    ToolScenario s;
    s.family = f;
    std::mt19937_64 rng(TrialSeed(seed, 0));
    const ToolTrial trial = MakeToolTrial(s, rng);
    double us[2] = {0, 0};
    const int reps = 20;
    for (int w = 0; w < 2; ++w) {
      const auto start = std::chrono::steady_clock::now();
      for (int r = 0; r < reps; ++r) {
        auto sol = SolveWay(trial, w == 0 ? kNominal : kFree, 2.0);
        if (!sol.ok()) return 2;
      }
      us[w] = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start)
                  .count() /
              reps;
    }
    std::printf("%-14s %12.0f %12.0f %8.1f\n", FamilyText(f).c_str(), us[0], us[1], us[1] / us[0]);
  }
  return check ? checks.Finish() : 0;
}

}  // namespace
}  // namespace handclasp::sim

int main(int argc, char** argv) {
  int trials = 200;
  std::uint64_t seed = 1;
  bool check = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--check") == 0) {
      check = true;
    } else if (std::strcmp(argv[i], "--trials") == 0 && i + 1 < argc) {
      trials = std::atoi(argv[++i]);
    } else if (std::strcmp(argv[i], "--prior-factor") == 0 && i + 1 < argc) {
      handclasp::sim::g_prior_factor = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "--seed") == 0 && i + 1 < argc) {
      seed = std::strtoull(argv[++i], nullptr, 10);
    } else {
      std::fprintf(stderr, "usage: tool_fit_bench [--trials N] [--seed S] [--check]\n");
      return 2;
    }
  }
  if (check) trials = 200;
  return handclasp::sim::Run(trials, seed, check);
}
