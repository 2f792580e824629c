// The `sim` backend (services/spirometry/devices/sim.cpp): the emitted values, sample by
// sample, against docs/spirometry.md's formula computed here — each breath A·(1 − cos 2πφ)/2
// over its period, plus the drift, plus white noise — and deterministic for a seed.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <numbers>
#include <utility>
#include <vector>

#include "services/spirometry/devices/sim.hpp"
#include "support/readings.hpp"

namespace tidal::services::spirometry {
namespace {

using namespace std::chrono_literals;

std::vector<double> first_samples(const SimSettings& settings, int count) {
  SimGenerator generator(settings);
  std::vector<double> values;
  for (int k = 0; k < count; ++k) values.push_back(generator.next());
  return values;
}

// docs/spirometry.md for breaths that all have the mean period and amplitude, without noise.
double formula_ml(const SimSettings& settings, int k) {
  const double t_s = k / settings.rate_hz;
  const double phase = std::fmod(t_s, settings.period_s) / settings.period_s;
  return settings.tidal_volume_ml * 0.5 * (1 - std::cos(2 * std::numbers::pi * phase)) +
         settings.drift_ml_min * t_s / 60;
}

SimSettings regular_breathing() {
  SimSettings settings;
  settings.seed = 5;
  settings.rate_hz = 50;
  settings.tidal_volume_ml = 450;
  settings.period_s = 3.7;
  settings.variability = 0;
  settings.noise_ml = 0;
  settings.drift_ml_min = 30;
  return settings;
}

TEST(SimGenerator, EmitsTheFormulaSampleBySample) {
  const SimSettings settings = regular_breathing();
  const std::vector<double> values = first_samples(settings, 50 * 120);  // 2 minutes
  for (int k = 0; k < int(values.size()); ++k)
    ASSERT_NEAR(values[k], formula_ml(settings, k), 1e-6) << "sample " << k;
}

TEST(SimGenerator, AddsWhiteNoiseOfTheConfiguredDeviation) {
  SimSettings settings = regular_breathing();
  settings.noise_ml = 4;
  const int count = 50 * 400;
  const std::vector<double> values = first_samples(settings, count);
  std::vector<double> noise(count);
  double sum = 0, squares = 0;
  for (int k = 0; k < count; ++k) {
    noise[k] = values[k] - formula_ml(settings, k);
    sum += noise[k];
    squares += noise[k] * noise[k];
  }
  const double mean = sum / count, deviation = std::sqrt(squares / count - mean * mean);
  double lag_one = 0;
  for (int k = 1; k < count; ++k) lag_one += (noise[k] - mean) * (noise[k - 1] - mean);
  lag_one /= (count - 1) * deviation * deviation;
  EXPECT_NEAR(mean, 0, 0.1);       // 4 / √20000 = 0.03 is one standard error
  EXPECT_NEAR(deviation, 4, 0.1);  // one standard error: 0.02
  EXPECT_NEAR(lag_one, 0, 0.03);   // white: no sample follows the last; one error 0.007
}

// Each breath of the emitted signal, found from the signal alone: without noise and drift a
// breath starts at 0 ml, so the breaths lie between the signal's local minima.
struct Breath {
  double period_s, amplitude_ml;
};

std::vector<Breath> breaths_in(const std::vector<double>& values, double rate_hz) {
  std::vector<int> minima;
  for (int k = 1; k + 1 < int(values.size()); ++k)
    if (values[k] < values[k - 1] && values[k] <= values[k + 1]) minima.push_back(k);
  std::vector<Breath> breaths;
  for (std::size_t b = 1; b < minima.size(); ++b) {
    double largest = 0;
    for (int k = minima[b - 1]; k < minima[b]; ++k) largest = std::max(largest, values[k]);
    breaths.push_back({(minima[b] - minima[b - 1]) / rate_hz, largest});
  }
  return breaths;
}

TEST(SimGenerator, BreathsVaryAroundTheMeans) {
  SimSettings settings;
  settings.seed = 3;
  settings.noise_ml = 0;
  settings.variability = 0.1;
  const std::vector<double> values = first_samples(settings, int(50 * 800));  // ~200 breaths
  for (double v : values) ASSERT_GE(v, 0) << "a breath below end-expiration";
  const std::vector<Breath> breaths = breaths_in(values, settings.rate_hz);
  ASSERT_GT(breaths.size(), 180u);
  ASSERT_LT(breaths.size(), 220u);
  // Mean and standard deviation of each breath's period and amplitude.
  const auto spread = [&](auto value) {
    double sum = 0, squares = 0;
    for (const Breath& breath : breaths) {
      sum += value(breath);
      squares += value(breath) * value(breath);
    }
    const double n = double(breaths.size()), mean = sum / n;
    return std::pair{mean, std::sqrt(squares / n - mean * mean)};
  };
  const auto [period_mean, period_deviation] = spread([](const Breath& b) { return b.period_s; });
  const auto [amplitude_mean, amplitude_deviation] =
      spread([](const Breath& b) { return b.amplitude_ml; });
  // Variability 0.1 of 4 s and of 500 ml. Standard errors over ~200 breaths: period 0.03 s and
  // its deviation 0.02 s, amplitude 3.5 ml and its deviation 2.5 ml.
  EXPECT_NEAR(period_mean, 4.0, 0.1);
  EXPECT_NEAR(period_deviation, 0.4, 0.08);
  EXPECT_NEAR(amplitude_mean, 500, 12);
  EXPECT_NEAR(amplitude_deviation, 50, 10);
}

TEST(SimGenerator, IsDeterministicForASeed) {
  SimSettings settings;
  settings.seed = 42;
  EXPECT_EQ(first_samples(settings, 2000), first_samples(settings, 2000));
  SimSettings other = settings;
  other.seed = 43;
  EXPECT_NE(first_samples(settings, 2000), first_samples(other, 2000));
}

// What the service reads: the device hands out the same formula, one reading per sample.
TEST(SimDevice, ReadsTheFormulaInOrder) {
  SimSettings settings = regular_breathing();
  settings.rate_hz = 1000;  // the largest a configuration allows, so the test takes 0.1 s
  SimDevice device(settings);
  device.open();
  std::uint64_t last_stamp_ns = 0;
  for (int k = 0; k < 100; ++k) {
    const auto reading = testing::read_ok(device, 1s);
    ASSERT_TRUE(reading) << "no reading " << k;
    EXPECT_NEAR(reading->raw, formula_ml(settings, k), 1e-6) << "reading " << k;
    EXPECT_EQ(reading->quality, 0u);
    EXPECT_GE(reading->stamp_ns, last_stamp_ns);
    last_stamp_ns = reading->stamp_ns;
  }
}

}  // namespace
}  // namespace tidal::services::spirometry
