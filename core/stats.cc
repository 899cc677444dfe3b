#include "core/stats.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace handclasp::stats {
namespace {

constexpr double kEps = 1e-15;
constexpr int kMaxIterations = 500;

// Continued fraction of the incomplete beta (modified Lentz).
double BetaContinuedFraction(double a, double b, double x) {
  const double tiny = 1e-300;
  double c = 1.0, d = 1.0 - (a + b) * x / (a + 1.0);
  if (std::abs(d) < tiny) d = tiny;
  d = 1.0 / d;
  double h = d;
  for (int m = 1; m <= kMaxIterations; ++m) {
    const double m2 = 2.0 * m;
    double aa = m * (b - m) * x / ((a + m2 - 1.0) * (a + m2));
    d = 1.0 + aa * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + aa / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    h *= d * c;
    aa = -(a + m) * (a + b + m) * x / ((a + m2) * (a + m2 + 1.0));
    d = 1.0 + aa * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + aa / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < kEps) break;
  }
  return h;
}

template <typename Cdf>
double Bisect(Cdf cdf, double p, double lo, double hi) {
  while (cdf(hi) < p) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-14 * (1.0 + hi); ++i) {
    const double mid = 0.5 * (lo + hi);
    (cdf(mid) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

double GammaP(double a, double x) {
  if (x <= 0) return 0.0;
  const double log_prefix = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1.0) {  // series
    double sum = 1.0 / a, term = sum;
    for (int n = 1; n < kMaxIterations; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::abs(term) < std::abs(sum) * kEps) break;
    }
    return sum * std::exp(log_prefix);
  }
  // continued fraction for Q = 1 - P (modified Lentz)
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < kMaxIterations; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < kEps) break;
  }
  return 1.0 - std::exp(log_prefix) * h;
}

double BetaI(double a, double b, double x) {
  if (x <= 0) return 0.0;
  if (x >= 1) return 1.0;
  const double log_front =
      std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x);
  if (x < (a + 1.0) / (a + b + 2.0)) {
    return std::exp(log_front) * BetaContinuedFraction(a, b, x) / a;
  }
  return 1.0 - std::exp(log_front) * BetaContinuedFraction(b, a, 1.0 - x) / b;
}

double ChiSquareCdf(double x, double dof) { return GammaP(0.5 * dof, 0.5 * x); }

double ChiSquareQuantile(double p, double dof) {
  return Bisect([dof](double x) { return ChiSquareCdf(x, dof); }, p, 0.0, dof + 10.0);
}

double FCdf(double x, double d1, double d2) {
  if (x <= 0) return 0.0;
  if (std::isinf(d2)) return ChiSquareCdf(x * d1, d1);
  return BetaI(0.5 * d1, 0.5 * d2, d1 * x / (d1 * x + d2));
}

double FQuantile(double p, double d1, double d2) {
  return Bisect([d1, d2](double x) { return FCdf(x, d1, d2); }, p, 0.0, 10.0);
}

double StudentTTwoSided(double p, double dof) { return std::sqrt(FQuantile(p, 1.0, dof)); }

namespace {
// log P(X = i) for X ~ Binomial(n, p), 0 < p < 1.
double LogBinomialPmf(int i, int n, double p) {
  return std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) + i * std::log(p) +
         (n - i) * std::log1p(-p);
}
}  // namespace

// By summing the probabilities: the k asked for here are small multiples of
// n p (a few hundred at 100,000 points), and terms far below the mode
// underflow to 0 harmlessly. (The continued fraction of BetaI needs about
// sqrt(n) iterations, which stops being accurate near n = 250,000.)
double BinomialCdf(int k, int n, double p) {
  if (k < 0) return 0.0;
  if (k >= n || p <= 0) return 1.0;
  if (p >= 1) return 0.0;
  double sum = 0;
  for (int i = 0; i <= k; ++i) sum += std::exp(LogBinomialPmf(i, n, p));
  return std::min(1.0, sum);
}

int BinomialQuantile(double level, int n, double p) {
  if (n <= 0 || p <= 0) return 0;
  if (p >= 1) return n;
  double sum = 0;
  for (int k = 0; k < n; ++k) {
    sum += std::exp(LogBinomialPmf(k, n, p));
    if (sum >= level) return k;
  }
  return n;
}

}  // namespace handclasp::stats
