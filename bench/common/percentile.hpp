// The one percentile of every benchmark's tables (bus_latency, surrogate_to_field, ...), so that
// a p50 or p99 means the same in each: nearest rank, the smallest value with at least the
// fraction q of all values at or below it. With 100 values p99 is the second largest.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <span>
#include <stdexcept>
#include <vector>

namespace tidal::bench {

// `sorted` ascending and not empty, q in [0, 1]; q = 0 gives the smallest value.
template <typename T>
T nearest_rank(std::span<const T> sorted, double q) {
  if (sorted.empty()) throw std::invalid_argument("a percentile of no values");
  // The tolerance keeps q·n = 7.000000000000001 (0.07 × 100) at rank 7.
  const double exact_rank = q * static_cast<double>(sorted.size()) * (1.0 - 1e-12);
  const auto rank = static_cast<std::size_t>(std::max(0.0, std::ceil(exact_rank)));
  return sorted[std::min(sorted.size() - 1, rank == 0 ? 0 : rank - 1)];
}

// The same for values in any order (a sorted copy).
template <typename T>
T percentile(std::vector<T> values, double q) {
  std::sort(values.begin(), values.end());
  return nearest_rank(std::span<const T>(values), q);
}

}  // namespace tidal::bench
