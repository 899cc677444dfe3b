// The nearest-rank quantile the benchmarks and latency tests report: the
// smallest sample value with at least a fraction q of the sample at or below
// it (p50 = q 0.50, p99 = q 0.99); 0 for an empty sample.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace handclasp::testing {

// `sorted` ascending.
inline double QuantileOfSorted(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0;
  const auto rank = static_cast<size_t>(std::ceil(q * static_cast<double>(sorted.size())));
  return sorted[std::min(std::max<size_t>(rank, 1), sorted.size()) - 1];
}

// Any order (sorts a copy).
inline double Quantile(std::vector<double> samples, double q) {
  std::sort(samples.begin(), samples.end());
  return QuantileOfSorted(samples, q);
}

}  // namespace handclasp::testing
