// The one percentile of Tidal: every benchmark's tables (bus_latency, surrogate_to_field, ...)
// and the services' own statistics (tidal-haptics' loop periods), so that a p50 or p99 means
// the same in each: nearest rank, the smallest value with at least the fraction q of all values
// at or below it. With 100 values p99 is the second largest.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <span>
#include <vector>

#include "base/error.hpp"

namespace tidal {

// Where the percentile q of `count` values lies among them sorted ascending; count > 0.
inline std::size_t nearest_rank_index(std::size_t count, double q) {
  if (count == 0) throw Error("a percentile of no values");
  // The tolerance keeps q·n = 7.000000000000001 (0.07 × 100) at rank 7.
  const double exact_rank = q * static_cast<double>(count) * (1.0 - 1e-12);
  const auto rank = static_cast<std::size_t>(std::max(0.0, std::ceil(exact_rank)));
  return std::min(count - 1, rank == 0 ? 0 : rank - 1);
}

// `sorted` ascending and not empty, q in [0, 1]; q = 0 gives the smallest value.
template <typename T>
T nearest_rank(std::span<const T> sorted, double q) {
  return sorted[nearest_rank_index(sorted.size(), q)];
}

// The same for values in any order (a sorted copy).
template <typename T>
T percentile(std::vector<T> values, double q) {
  std::sort(values.begin(), values.end());
  return nearest_rank(std::span<const T>(values), q);
}

// The same in place, allocating nothing (a real-time loop's statistics): reorders `values`.
template <typename T>
T percentile_in_place(std::span<T> values, double q) {
  const auto at =
      values.begin() + static_cast<std::ptrdiff_t>(nearest_rank_index(values.size(), q));
  std::nth_element(values.begin(), at, values.end());
  return *at;
}

}  // namespace tidal
