// The `sim` backend's generator (services/spirometry/devices/sim.cpp): deterministic for a
// seed, breaths around the configured means.
#include <gtest/gtest.h>

#include <vector>

#include "services/spirometry/devices/sim.hpp"

namespace tidal::services::spirometry {
namespace {

std::vector<double> first_samples(const SimSettings& settings, int count) {
  SimGenerator generator(settings);
  std::vector<double> values;
  for (int k = 0; k < count; ++k) values.push_back(generator.next());
  return values;
}

TEST(SimGenerator, IsDeterministicForASeed) {
  SimSettings settings;
  settings.seed = 42;
  EXPECT_EQ(first_samples(settings, 2000), first_samples(settings, 2000));
  SimSettings other = settings;
  other.seed = 43;
  EXPECT_NE(first_samples(settings, 2000), first_samples(other, 2000));
}

TEST(SimGenerator, BreathesAroundTheMeansWithDrift) {
  SimSettings settings;
  settings.seed = 3;
  settings.noise_ml = 0;
  settings.drift_ml_min = 120;
  SimGenerator generator(settings);
  double amplitude_sum = 0, period_sum = 0, first = 0, last = 0;
  int breaths = 0, last_breath = 1;
  const int samples = int(50 * 400);  // 400 s: about 100 breaths
  for (int k = 0; k < samples; ++k) {
    const double v = generator.next();
    if (k == 0) first = v;
    last = v;
    if (generator.breaths() != last_breath) {
      last_breath = generator.breaths();
      amplitude_sum += generator.amplitude_ml();
      period_sum += generator.period_s();
      ++breaths;
    }
  }
  EXPECT_GT(breaths, 90);
  EXPECT_LT(breaths, 110);
  EXPECT_NEAR(amplitude_sum / breaths, 500, 25);
  EXPECT_NEAR(period_sum / breaths, 4, 0.2);
  EXPECT_EQ(first, 0);  // starts at end-expiration on the undrifted baseline
  // The baseline has drifted by 120 ml/min · 400 s; the breath adds 0 … its amplitude.
  EXPECT_GT(last, 799);
}

}  // namespace
}  // namespace tidal::services::spirometry
