// solve_scaling_bench: what a solve costs from 12 to 100,000 points.
//
//   solve_scaling_bench [--max-n N] [--seed S] [benchmark flags]
//   solve_scaling_bench --check
//
// 1. Scaling. For every installation family (floor:floor, floor:ceiling,
//    floor:wall, tilted:30:floor, general) and method (optimal, robust,
//    auto), clean sets of n = 12, 100, 1,000, 10,000 and 100,000 points
//    (uniform in a 1.2 x 1.2 x 0.7 m box, 0.3 mm noise per coordinate in both
//    robots): the time of handclasp::Solve (best of R runs, ms; best, so that
//    a burst of the other builds on the machine does not count), the peak
//    memory of the row (MiB: the high-water RSS of a forked child that makes
//    the points and solves them, less its RSS when it started), the outliers,
//    and per family and method the growth exponent, the least-squares slope
//    of log time over log n for n >= 1,000.
// 2. Stop latency. 100,000 floor:wall points, auto, with a StopCheck that
//    turns DEADLINE_EXCEEDED at a deadline set at fractions of the solve's
//    own time: the time from the deadline to Solve returning.
// 3. Baseline of the old cost: the pairwise duplicate check the core ran
//    before (every pair compared) at 1,000, 3,000 and 10,000 points, and its
//    exponent, measured here next to the linear one.
// 4. Google Benchmark: the bare fit of 12 points (the optimal estimator on
//    the free family: validation, Kabsch, residuals) against Eigen::umeyama on
//    the same points, and the full Solve with uncertainty and diagnostics
//    (optimal and auto); the ratios to umeyama.
//
// --check (ctest bench.solve_scaling_check, label bench-check): parts 1-4 at
// a reduced size (floor:floor and floor:wall, optimal and auto, n = 12,
// 1,000, 10,000, 100,000; 3 stop deadlines; 0.1 s per Google Benchmark),
// then the figures of the README (section "Benchmarks") against bounds: one
// PASS/FAIL line each, exit 1 when one fails. The bounds and their margins
// are in CheckFigures below.
#include <benchmark/benchmark.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/estimator.h"
#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// CPU time of this process, ms: what a solve costs without the time the
// shared machine's other jobs hold the core.
double CpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

// ---------------------------------------------------------------------------
// Simulated clean sets.

// A pose of `model`'s family (fixed, so that every run solves the same sets).
Eigen::Matrix3d TruthFor(const Model& model) {
  switch (model.family.kind) {
    case FamilyKind::kAboutZ:
      return Rz(DegToRad(-44.5)) * model.family.AboutZOffset();
    case FamilyKind::kKnownTilt: {
      const double angles[2] = {DegToRad(37.0), DegToRad(-121.0)};
      return model.family.Rotation(angles);
    }
    case FamilyKind::kFree:
      break;
  }
  return Eigen::Quaterniond(0.6, -0.3, 0.5, 0.55).normalized().toRotationMatrix();
}

PointPairs CleanSet(const Model& model, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed + static_cast<std::uint64_t>(n));
  std::uniform_real_distribution<double> x(200, 1400), y(-600, 600), z(200, 900);
  std::normal_distribution<double> noise(0, 0.3);
  const Eigen::Matrix3d r = TruthFor(model);
  const Eigen::Vector3d t(1400, 600, 900);
  PointPairs points(n);
  for (auto& p : points) {
    const Eigen::Vector3d b1(x(rng), y(rng), z(rng));
    p.b2_p_mm = r.transpose() * (b1 - t);
    p.b1_p_mm = b1;
    for (int k = 0; k < 3; ++k) {
      p.b1_p_mm[k] += noise(rng);
      p.b2_p_mm[k] += noise(rng);
    }
  }
  return points;
}

// ---------------------------------------------------------------------------
// 1. Scaling, one forked child per row.

struct RowResult {
  bool ok = false;
  double best_ms = 0;      // wall clock
  double best_cpu_ms = 0;  // CPU time of the (single-threaded) solve
  int runs = 0;
  double peak_mib = 0;  // high-water RSS growth of the row
  int outliers = 0;
  char estimator[16] = {};
  char error[160] = {};
};

struct Row {
  std::string family;
  std::string method;
  int n = 0;
  RowResult r;
};

// VmRSS or VmHWM of this process, KiB (0 if /proc is unreadable).
long ProcStatusKib(const char* key) {
  std::ifstream status("/proc/self/status");
  std::string line;
  const size_t len = std::strlen(key);
  while (std::getline(status, line)) {
    if (line.compare(0, len, key) == 0) return std::atol(line.c_str() + len + 1);
  }
  return 0;
}

int RunsFor(int n, bool check) {
  if (n >= 100000) return 2;
  if (n >= 10000) return 3;
  return check ? 5 : 9;
}

// In the child: reset the RSS high-water mark (clear_refs 5, Linux >= 4.0),
// make the points, solve them `runs` times (more for tiny sets, until 0.1 s),
// report through `fd`.
[[noreturn]] void RunRowInChild(const Row& row, std::uint64_t seed, bool check, int fd) {
  RowResult out;
  { std::ofstream("/proc/self/clear_refs") << "5"; }
  const long rss0_kib = ProcStatusKib("VmRSS:");
  const auto model = ParseModel(row.family);
  const auto kind = ParseEstimatorKind(row.method);
  if (model.ok() && kind.ok()) {
    const Problem problem{CleanSet(*model, row.n, seed), *model};
    double best = INFINITY, best_cpu = INFINITY, total = 0;
    int runs = 0;
    const int min_runs = RunsFor(row.n, check);
    while (runs < min_runs || (total < 100 && runs < 2000)) {
      const auto start = Clock::now();
      const double cpu0 = CpuMs();
      const auto s = Solve(problem, *kind);
      const double cpu = CpuMs() - cpu0;
      const double ms = MsSince(start);
      ++runs;
      total += ms;
      best = std::min(best, ms);
      best_cpu = std::min(best_cpu, cpu);
      if (!s.ok()) {
        std::snprintf(out.error, sizeof out.error, "%s", s.status().ToString().c_str());
        break;
      }
      out.ok = true;
      out.outliers = static_cast<int>(s->outliers.size());
      std::snprintf(out.estimator, sizeof out.estimator, "%s",
                    std::string(EstimatorName(s->estimator)).c_str());
    }
    out.best_ms = best;
    out.best_cpu_ms = best_cpu;
    out.runs = runs;
  }
  out.peak_mib = static_cast<double>(ProcStatusKib("VmHWM:") - rss0_kib) / 1024.0;
  const ssize_t written = write(fd, &out, sizeof out);
  _exit(written == static_cast<ssize_t>(sizeof out) ? 0 : 1);
}

RowResult RunRow(const Row& row, std::uint64_t seed, bool check) {
  int fds[2];
  RowResult result;
  if (pipe(fds) != 0) {
    std::snprintf(result.error, sizeof result.error, "pipe failed");
    return result;
  }
  std::fflush(stdout);
  const pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    RunRowInChild(row, seed, check, fds[1]);
  }
  close(fds[1]);
  if (pid < 0 || read(fds[0], &result, sizeof result) != static_cast<ssize_t>(sizeof result)) {
    result = RowResult{};
    std::snprintf(result.error, sizeof result.error, "the row's child process failed");
  }
  close(fds[0]);
  if (pid > 0) waitpid(pid, nullptr, 0);
  return result;
}

// Least-squares slope of log(CPU time) (or wall time) over log(n), for
// n >= 1000.
double GrowthExponent(const std::vector<Row>& rows, const std::string& family,
                      const std::string& method, bool wall = false) {
  std::vector<std::pair<double, double>> xy;
  for (const Row& row : rows) {
    if (row.family == family && row.method == method && row.n >= 1000 && row.r.ok) {
      xy.emplace_back(std::log(row.n), std::log(wall ? row.r.best_ms : row.r.best_cpu_ms));
    }
  }
  if (xy.size() < 2) return NAN;
  double mx = 0, my = 0;
  for (const auto& [x, y] : xy) {
    mx += x;
    my += y;
  }
  mx /= xy.size();
  my /= xy.size();
  double sxy = 0, sxx = 0;
  for (const auto& [x, y] : xy) {
    sxy += (x - mx) * (y - my);
    sxx += (x - mx) * (x - mx);
  }
  return sxy / sxx;
}

std::vector<Row> RunScaling(const std::vector<std::string>& families,
                            const std::vector<std::string>& methods, const std::vector<int>& sizes,
                            std::uint64_t seed, bool check) {
  std::printf(
      "1. Scaling: clean sets, time of Solve (best of R runs: wall clock and CPU), peak memory "
      "of the row\n\n%-16s %-8s %7s %11s %11s %9s %5s %9s %8s %-8s\n",
      "family", "method", "n", "time_ms", "cpu_ms", "cpu_us/pt", "R", "peak_MiB", "outliers",
      "ran");
  std::vector<Row> rows;
  for (const auto& family : families) {
    for (const auto& method : methods) {
      for (const int n : sizes) {
        Row row{family, method, n, {}};
        row.r = RunRow(row, seed, check);
        if (row.r.ok) {
          std::printf("%-16s %-8s %7d %11.3f %11.3f %9.3f %5d %9.1f %8d %-8s\n", family.c_str(),
                      method.c_str(), n, row.r.best_ms, row.r.best_cpu_ms,
                      1000 * row.r.best_cpu_ms / n, row.r.runs, row.r.peak_mib, row.r.outliers,
                      row.r.estimator);
        } else {
          std::printf("%-16s %-8s %7d  ERROR %s\n", family.c_str(), method.c_str(), n, row.r.error);
        }
        std::fflush(stdout);
        rows.push_back(row);
      }
      std::printf("%-16s %-8s growth exponent (n >= 1000): %.3f\n", family.c_str(), method.c_str(),
                  GrowthExponent(rows, family, method));
    }
  }
  return rows;
}

// ---------------------------------------------------------------------------
// 2. Stop latency.

struct StopLatency {
  double solve_ms = 0;
  std::vector<double> latencies_ms;  // per deadline that stopped a solve
  int finished_in_time = 0;          // solves that finished before their deadline
  int ran_past = 0;                  // solves that finished OK after their deadline
  int wrong_status = 0;
};

StopLatency MeasureStopLatency(int n, const std::vector<double>& fractions, std::uint64_t seed) {
  StopLatency out;
  const Model model = *ParseModel("floor:wall");
  Problem problem{CleanSet(model, n, seed), model};
  out.solve_ms = INFINITY;
  auto start = Clock::now();
  for (int run = 0; run < 2; ++run) {  // the faster of two, so most deadlines fall inside
    start = Clock::now();
    if (!Solve(problem, EstimatorKind::kAuto).ok()) ++out.wrong_status;
    out.solve_ms = std::min(out.solve_ms, MsSince(start));
  }
  std::printf(
      "\n2. Stop latency: %d floor:wall points, auto (%.0f ms unstopped); a StopCheck turns "
      "DEADLINE_EXCEEDED at the deadline\n\n%12s %12s %10s\n",
      n, out.solve_ms, "deadline_ms", "latency_ms", "status");
  for (const double f : fractions) {
    Clock::time_point deadline;
    problem.stop = [&deadline]() -> Status {
      return Clock::now() >= deadline ? Status(StatusCode::kDeadlineExceeded, "deadline")
                                      : Status::Ok();
    };
    start = Clock::now();
    deadline = start + std::chrono::microseconds(static_cast<long>(1000 * f * out.solve_ms));
    const auto s = Solve(problem, EstimatorKind::kAuto);
    const auto end = Clock::now();
    const double latency = std::chrono::duration<double, std::milli>(end - deadline).count();
    const char* status = s.ok() ? "finished" : StatusCodeName(s.status().code());
    std::printf("%12.1f %12.2f %10s\n", f * out.solve_ms, latency, status);
    if (s.ok()) {
      (end > deadline ? out.ran_past : out.finished_in_time) += 1;
    } else if (s.status().code() != StatusCode::kDeadlineExceeded) {
      ++out.wrong_status;
    } else {
      out.latencies_ms.push_back(latency);
    }
  }
  return out;
}

// ---------------------------------------------------------------------------
// 3. The old pairwise duplicate check, as a baseline of the quadratic cost.

int PairwiseDuplicates(const PointPairs& points) {
  int pairs = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    for (size_t j = i + 1; j < points.size(); ++j) {
      if ((points[i].b1_p_mm - points[j].b1_p_mm).norm() < tol::kDuplicate_mm &&
          (points[i].b2_p_mm - points[j].b2_p_mm).norm() < tol::kDuplicate_mm) {
        ++pairs;
      }
    }
  }
  return pairs;
}

struct Baseline {
  std::vector<std::pair<int, double>> ms;  // n, best time
  double exponent = NAN;
};

Baseline MeasurePairwise(const std::vector<int>& sizes, std::uint64_t seed) {
  Baseline b;
  std::printf(
      "\n3. Baseline: the pairwise duplicate check the core used before, alone\n\n%7s %11s\n", "n",
      "time_ms");
  const Model model = *ParseModel("floor:floor");
  std::vector<std::pair<double, double>> xy;
  for (const int n : sizes) {
    const PointPairs points = CleanSet(model, n, seed);
    double best = INFINITY;
    int found = 0;
    for (int run = 0; run < 3; ++run) {
      const auto start = Clock::now();
      found += PairwiseDuplicates(points);
      best = std::min(best, MsSince(start));
    }
    benchmark::DoNotOptimize(found);
    std::printf("%7d %11.3f\n", n, best);
    b.ms.emplace_back(n, best);
    xy.emplace_back(std::log(n), std::log(best));
  }
  double mx = 0, my = 0, sxy = 0, sxx = 0;
  for (const auto& [x, y] : xy) {
    mx += x / xy.size();
    my += y / xy.size();
  }
  for (const auto& [x, y] : xy) {
    sxy += (x - mx) * (y - my);
    sxx += (x - mx) * (x - mx);
  }
  b.exponent = sxy / sxx;
  std::printf("growth exponent: %.3f\n", b.exponent);
  return b;
}

// ---------------------------------------------------------------------------
// 4. Google Benchmark: 12 points against Eigen::umeyama.

struct TwelvePoints {
  Problem problem;
  Eigen::Matrix<double, 3, 12> b1, b2;
};

const TwelvePoints& Twelve() {
  static const TwelvePoints twelve = [] {
    TwelvePoints t;
    const Model model = *ParseModel("general");
    t.problem = Problem{CleanSet(model, 12, 7), model};
    for (int i = 0; i < 12; ++i) {
      t.b1.col(i) = t.problem.points[i].b1_p_mm;
      t.b2.col(i) = t.problem.points[i].b2_p_mm;
    }
    return t;
  }();
  return twelve;
}

void BM_Umeyama12(benchmark::State& state) {
  const TwelvePoints& t = Twelve();
  for (auto _ : state) {
    Eigen::Matrix4d b1_T_b2 = Eigen::umeyama(t.b2, t.b1, /*with_scaling=*/false);
    benchmark::DoNotOptimize(b1_T_b2);
  }
}
BENCHMARK(BM_Umeyama12);

void BM_Fit12(benchmark::State& state) {
  const TwelvePoints& t = Twelve();
  const auto estimator = MakeEstimator(EstimatorKind::kOptimal);
  for (auto _ : state) {
    auto s = estimator->Solve(t.problem);
    benchmark::DoNotOptimize(s);
  }
}
BENCHMARK(BM_Fit12);

void BM_FullSolveOptimal12(benchmark::State& state) {
  const TwelvePoints& t = Twelve();
  for (auto _ : state) {
    auto s = Solve(t.problem, EstimatorKind::kOptimal);
    benchmark::DoNotOptimize(s);
  }
}
BENCHMARK(BM_FullSolveOptimal12);

void BM_FullSolveAuto12(benchmark::State& state) {
  const TwelvePoints& t = Twelve();
  for (auto _ : state) {
    auto s = Solve(t.problem, EstimatorKind::kAuto);
    benchmark::DoNotOptimize(s);
  }
}
BENCHMARK(BM_FullSolveAuto12);

// Prints as the console reporter does and keeps each benchmark's real time
// per iteration (ns).
class Collecting final : public benchmark::ConsoleReporter {
 public:
  Collecting() : ConsoleReporter(OO_Tabular) {}
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& run : runs) {
      if (run.error_occurred || run.run_type != Run::RT_Iteration) continue;
      ns[run.benchmark_name()] = run.GetAdjustedRealTime() *
                                 benchmark::GetTimeUnitMultiplier(benchmark::kNanosecond) /
                                 benchmark::GetTimeUnitMultiplier(run.time_unit);
    }
  }
  std::map<std::string, double> ns;
};

struct Ratios {
  double umeyama_ns = NAN, fit = NAN, full_optimal = NAN, full_auto = NAN;
};

Ratios RunGoogleBenchmarks(int argc, char** argv) {
  std::printf("\n4. Google Benchmark: 12 points (general) against Eigen::umeyama\n\n");
  std::fflush(stdout);
  benchmark::Initialize(&argc, argv);
  Collecting reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  Ratios r;
  const auto get = [&reporter](const char* name) {
    const auto it = reporter.ns.find(name);
    return it == reporter.ns.end() ? NAN : it->second;
  };
  r.umeyama_ns = get("BM_Umeyama12");
  r.fit = get("BM_Fit12") / r.umeyama_ns;
  r.full_optimal = get("BM_FullSolveOptimal12") / r.umeyama_ns;
  r.full_auto = get("BM_FullSolveAuto12") / r.umeyama_ns;
  std::printf(
      "\nratios to Eigen::umeyama (%.0f ns): bare fit %.2fx, full solve optimal %.1fx, full "
      "solve auto (robust) %.0fx\n",
      r.umeyama_ns, r.fit, r.full_optimal, r.full_auto);
  return r;
}

// ---------------------------------------------------------------------------
// --check.

class Checker {
 public:
  void AtMost(const std::string& figure, double value, double bound, const std::string& readme) {
    Report(value <= bound, figure, value, (value <= bound ? "<= " : "> "), bound, readme);
  }
  void AtLeast(const std::string& figure, double value, double bound, const std::string& readme) {
    Report(value >= bound, figure, value, (value >= bound ? ">= " : "< "), bound, readme);
  }
  int Summary() const {
    std::printf("\n%d figures checked, %zu failed%s\n", checked_, failures_.size(),
                failures_.empty() ? "" : ":");
    for (const auto& line : failures_) std::printf("FAIL %s\n", line.c_str());
    return failures_.empty() ? 0 : 1;
  }

 private:
  void Report(bool pass, const std::string& figure, double value, const char* relation,
              double bound, const std::string& readme) {
    ++checked_;
    char line[256];
    std::snprintf(line, sizeof line, "%s: %.4g %s%.4g (README: %s)", figure.c_str(), value,
                  relation, bound, readme.c_str());
    std::printf("%s %s\n", pass ? "PASS" : "FAIL", line);
    if (!pass) failures_.emplace_back(line);
  }
  int checked_ = 0;
  std::vector<std::string> failures_;
};

const Row* FindRow(const std::vector<Row>& rows, const std::string& family,
                   const std::string& method, int n) {
  for (const Row& row : rows) {
    if (row.family == family && row.method == method && row.n == n) return &row;
  }
  return nullptr;
}

// The bounds. Targets (README): at 100,000 points optimal <= 0.3 s and auto
// <= 2 s, growth exponent <= 1.2, peak memory <= 300 MB, stop within 100 ms.
// Absolute times get 3x (optimal) and 2x (auto) margins for a shared,
// loaded machine (observed in solo runs: see the README); the exponent, a
// ratio within the run, 1.25 (observed 0.7-1.05, the robust rows below 1
// because their minimal-subset search costs the same at every n); memory is
// not noisy and gets none; the stop latency 2.5x (observed 1-20 ms). The
// baseline must show its quadratic cost (exponent >= 1.8; observed ~2.0) and
// the ratios to umeyama stay below ceilings 5x above the observed values
// (bare fit ~3-6x, full solve optimal ~20-40x).
constexpr double kOptimalCeiling_ms = 900, kAutoCeiling_ms = 4000;
constexpr double kExponentCeiling = 1.25;
constexpr double kPeakCeiling_mib = 300 / 1.048576;  // 300 MB
constexpr double kStopLatencyCeiling_ms = 250;
constexpr double kBaselineExponentFloor = 1.8;
constexpr double kFitRatioCeiling = 30, kFullOptimalRatioCeiling = 200;

int CheckFigures(const std::vector<Row>& rows, const std::vector<std::string>& families,
                 const std::vector<std::string>& methods, const StopLatency& stop,
                 const Baseline& baseline, const Ratios& ratios) {
  std::printf("\nChecks (bounds and margins: CheckFigures in solve_scaling_bench.cc)\n\n");
  Checker c;
  for (const Row& row : rows) {
    if (!row.r.ok) c.AtMost("solve failed: " + row.family + " " + row.method, 1, 0, "no error");
  }
  for (const auto& family : families) {
    for (const auto& method : methods) {
      const std::string name = family + " " + method;
      if (const Row* r = FindRow(rows, family, method, 100000); r != nullptr && r->r.ok) {
        if (method == "optimal") {
          c.AtMost("time [ms] at 100,000, " + name, r->r.best_ms, kOptimalCeiling_ms,
                   "optimal <= 0.3 s");
        } else if (method == "auto") {
          c.AtMost("time [ms] at 100,000, " + name, r->r.best_ms, kAutoCeiling_ms, "auto <= 2 s");
        }
        c.AtMost("peak memory [MiB] at 100,000, " + name, r->r.peak_mib, kPeakCeiling_mib,
                 "<= 300 MB");
      }
      c.AtMost("growth exponent, " + name, GrowthExponent(rows, family, method), kExponentCeiling,
               "<= 1.2");
    }
  }
  c.AtMost("solves that ran past their deadline or answered another error",
           stop.ran_past + stop.wrong_status, 0, "a stopped solve answers DEADLINE_EXCEEDED");
  if (!stop.latencies_ms.empty()) {
    c.AtMost("worst stop latency [ms] at 100,000, auto",
             *std::max_element(stop.latencies_ms.begin(), stop.latencies_ms.end()),
             kStopLatencyCeiling_ms, "< 100 ms");
  }
  c.AtLeast("growth exponent of the old pairwise check", baseline.exponent, kBaselineExponentFloor,
            "quadratic before");
  c.AtMost("bare fit / Eigen::umeyama, 12 points", ratios.fit, kFitRatioCeiling, "the ratios");
  c.AtMost("full solve (optimal) / Eigen::umeyama, 12 points", ratios.full_optimal,
           kFullOptimalRatioCeiling, "the ratios");
  return c.Summary();
}

}  // namespace
}  // namespace handclasp

int main(int argc, char** argv) {
  using namespace handclasp;
  bool check = false;
  int max_n = 100000;
  std::uint64_t seed = 1;
  // Our flags; the rest goes to Google Benchmark.
  std::vector<char*> rest = {argv[0]};
  static char min_time[] = "--benchmark_min_time=0.1";
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--check") {
      check = true;
    } else if (arg == "--max-n" && i + 1 < argc) {
      max_n = std::atoi(argv[++i]);
    } else if (arg == "--seed" && i + 1 < argc) {
      seed = std::strtoull(argv[++i], nullptr, 10);
    } else if (arg == "--help" || arg == "-h") {
      std::printf(
          "usage: solve_scaling_bench [--check] [--max-n N] [--seed S] [--benchmark_...]\n");
      return 0;
    } else {
      rest.push_back(argv[i]);
    }
  }
  if (check) rest.push_back(min_time);

  std::vector<std::string> families = {"floor:floor", "floor:ceiling", "floor:wall",
                                       "tilted:30:floor", "general"};
  std::vector<std::string> methods = {"optimal", "robust", "auto"};
  std::vector<int> sizes = {12, 100, 1000, 10000, 100000};
  std::vector<double> fractions = {0.05, 0.2, 0.4, 0.6, 0.8, 0.95};
  if (check) {
    families = {"floor:floor", "floor:wall"};
    methods = {"optimal", "auto"};
    sizes = {12, 1000, 10000, 100000};
    fractions = {0.05, 0.35, 0.7};
  }
  sizes.erase(std::remove_if(sizes.begin(), sizes.end(), [max_n](int n) { return n > max_n; }),
              sizes.end());

  const auto start = Clock::now();
  const std::vector<Row> rows = RunScaling(families, methods, sizes, seed, check);
  const StopLatency stop = MeasureStopLatency(std::min(max_n, 100000), fractions, seed);
  const Baseline baseline = MeasurePairwise({1000, 3000, 10000}, seed);
  int bench_argc = static_cast<int>(rest.size());
  const Ratios ratios = RunGoogleBenchmarks(bench_argc, rest.data());
  std::printf("\ntotal %.1f s\n", MsSince(start) / 1000);
  if (!check) return 0;
  return CheckFigures(rows, families, methods, stop, baseline, ratios);
}
