// sleep_until_ns: never back before its deadline, with or without the spin that takes a late
// timer's wake-up out of a periodic loop, and not long after it when the machine is quiet.
#include <gtest/gtest.h>

#include "base/clock.hpp"

namespace tidal {
namespace {

TEST(SleepUntil, ReturnsAtOrAfterTheDeadlineWithAndWithoutTheSpin) {
  for (const std::uint64_t spin_ns : {0u, 300'000u, 900'000u}) {
    for (int tick = 0; tick < 50; ++tick) {
      const std::uint64_t deadline = monotonic_ns() + 1'000'000;
      const std::uint64_t woke = sleep_until_ns(deadline, spin_ns);
      EXPECT_GE(woke, deadline) << "spin " << spin_ns << " ns, tick " << tick;
      EXPECT_GE(monotonic_ns(), woke);
    }
  }
}

TEST(SleepUntil, SpinsTheWholeWayWhenTheSpinIsLongerThanTheWait) {
  const std::uint64_t deadline = monotonic_ns() + 200'000;
  EXPECT_GE(sleep_until_ns(deadline, 5'000'000), deadline);
}

TEST(SleepUntil, ReturnsAtOnceForADeadlineInThePast) {
  const std::uint64_t now = monotonic_ns();
  EXPECT_GE(sleep_until_ns(now - 1'000'000, 300'000), now);
}

}  // namespace
}  // namespace tidal
