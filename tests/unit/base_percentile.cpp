// base/percentile.hpp: nearest rank as docs/performance.md states it.
#include "base/percentile.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <numeric>
#include <span>
#include <vector>

namespace tidal {
namespace {

std::vector<double> one_to(int n) {
  std::vector<double> values(n);
  std::iota(values.begin(), values.end(), 1.0);
  return values;
}

TEST(Percentile, IsTheNearestRank) {
  const std::vector<double> values = one_to(100);
  EXPECT_EQ(percentile(values, 0.50), 50);
  EXPECT_EQ(percentile(values, 0.99), 99);  // the second largest of 100
  EXPECT_EQ(percentile(values, 0.07), 7);   // 0.07 × 100 is 7.000000000000001 in doubles
  EXPECT_EQ(percentile(values, 1.0), 100);
  EXPECT_EQ(percentile(values, 0.0), 1);
  EXPECT_EQ(percentile(one_to(10), 0.99), 10);
  EXPECT_EQ(percentile(one_to(10), 0.5), 5);
  EXPECT_EQ(percentile(one_to(11), 0.5), 6);  // the median of an odd count
  EXPECT_EQ(percentile(std::vector<double>{42}, 0.99), 42);
}

TEST(Percentile, SortsACopyOfValuesInAnyOrder) {
  const std::vector<std::uint64_t> shuffled{30, 10, 50, 20, 40};
  EXPECT_EQ(percentile(shuffled, 0.5), 30u);
  EXPECT_EQ(percentile(shuffled, 0.8), 40u);
  EXPECT_EQ(shuffled.front(), 30u);  // the caller's values stay as they were
}

TEST(Percentile, InPlaceIsTheSameNearestRank) {
  std::vector<double> values = {7, 3, 9, 1, 5, 2, 8, 4, 6, 10};
  for (const double q : {0.0, 0.07, 0.5, 0.99, 1.0}) {
    std::vector<double> scratch = values;
    EXPECT_EQ(percentile_in_place(std::span<double>(scratch), q), percentile(values, q)) << q;
  }
}

TEST(Percentile, OfNoValuesIsAnError) {
  EXPECT_THROW(percentile(std::vector<double>{}, 0.5), Error);
}

}  // namespace
}  // namespace tidal
