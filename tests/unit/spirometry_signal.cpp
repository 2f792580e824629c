// The spirometry service's signal processing (services/spirometry/signal.cpp) on signals whose
// answers are known: a sine's derivative, a flow's integral, a linear drift.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>

#include "msg/surrogate_sample.hpp"
#include "services/spirometry/signal.hpp"

namespace tidal::services::spirometry {
namespace {

constexpr double kRateHz = 50;
constexpr std::uint64_t kStartNs = 1'700'000'000'000'000'000ull;  // epoch stamps, as a device gives
std::uint64_t stamp_of(int k) {
  return kStartNs + std::uint64_t(k) * 20'000'000ull;
}
double time_of(int k) {
  return k / kRateHz;
}

TEST(CausalDerivative, FollowsASineWithTheDocumentedDelay) {
  const double amplitude_ml = 250, omega = 2 * std::numbers::pi / 4.0;  // 4 s breaths
  CausalDerivative derivative(9);
  ASSERT_EQ(derivative.delay_samples(), 4.0);
  const double delay_s = derivative.delay_samples() / kRateHz;  // 80 ms
  double worst_delayed = 0, worst_undelayed = 0;
  for (int k = 0; k < 500; ++k) {
    const double t = time_of(k);
    const double dv = derivative.add(amplitude_ml * std::sin(omega * t), stamp_of(k));
    if (k < 8) continue;  // the window is full from sample 8 on
    worst_delayed = std::max(worst_delayed,
                             std::abs(dv - amplitude_ml * omega * std::cos(omega * (t - delay_s))));
    worst_undelayed =
        std::max(worst_undelayed, std::abs(dv - amplitude_ml * omega * std::cos(omega * t)));
  }
  // Amplitude and phase: within 0.25 % of the peak flow (393 ml/s) once the delay is counted
  // (a least-squares slope shrinks a sine by ω²h²·Σj⁴/(6·Σj²), 0.19 % here);
  // without it, off by the 80 ms phase (about 49 ml/s).
  EXPECT_LT(worst_delayed, 1.0);
  EXPECT_GT(worst_undelayed, 40);
}

TEST(CausalDerivative, IsExactForALineAndUsesTheStamps) {
  CausalDerivative derivative(5);
  EXPECT_EQ(derivative.add(10, stamp_of(0)), 0);  // one sample: no slope yet
  // Uneven stamps (a missed poll): the slope still comes out exact.
  const int ks[] = {1, 2, 4, 5, 8};
  double dv = 0;
  for (int k : ks) dv = derivative.add(10 + 30 * time_of(k), stamp_of(k));
  EXPECT_NEAR(dv, 30, 1e-9);
}

TEST(FlowIntegrator, IntegratesByTheTrapezoidalRule) {
  FlowIntegrator integrator;
  for (int k = 0; k <= 100; ++k) integrator.add(100, stamp_of(k));  // 100 ml/s for 2 s
  EXPECT_NEAR(integrator.volume_ml(), 200, 1e-9);
  // A ramp is integrated exactly by trapezoids: ∫0..2 50·t dt = 100.
  FlowIntegrator ramp;
  for (int k = 0; k <= 100; ++k) ramp.add(50 * time_of(k), stamp_of(k));
  EXPECT_NEAR(ramp.volume_ml(), 100, 1e-9);
  // After restart the gap is not integrated, the volume is kept.
  ramp.restart();
  ramp.add(1000, stamp_of(1000));
  EXPECT_NEAR(ramp.volume_ml(), 100, 1e-9);
}

// A breath of 0 … 500 ml every 4 s on a baseline that drifts by 60 ml/min.
double drifting_breath(double t) {
  return 250 * (1 - std::cos(2 * std::numbers::pi * t / 4.0)) + 60.0 * t / 60.0;
}

TEST(DriftCorrector, RemovesALinearDriftWithinThreeBreaths) {
  SignalSettings settings;
  settings.drift_correction = true;
  SignalChain chain(settings, Quantity::volume, {});
  int moves = 0;
  double worst_trough = 0, worst_peak = 0;
  for (int k = 0; k < 50 * 40; ++k) {  // 10 breaths
    const double t = time_of(k);
    const Processed out = chain.add(drifting_breath(t), stamp_of(k));
    if (out.quality & msg::SurrogateSample::QUALITY_DRIFT_CORRECTED) ++moves;
    if (t < 12) continue;  // from the fourth breath on
    const double phase = std::fmod(t, 4.0);
    if (phase < 1e-6 || phase > 4 - 1e-6)
      worst_trough = std::max(worst_trough, std::abs(out.volume_ml));
    if (std::abs(phase - 2.0) < 1e-6)
      worst_peak = std::max(worst_peak, std::abs(out.volume_ml - 500));
  }
  // Without correction the baseline would have risen 10 ml per breath, 40 ml by the fourth.
  EXPECT_LT(worst_trough, 0.5);
  EXPECT_LT(worst_peak, 0.5);
  EXPECT_GE(moves, 9);  // once per breath: the baseline moves when a trough is confirmed
  EXPECT_LE(moves, 10);
}

TEST(DriftCorrector, RemovesTheDriftsSlopeFromTheDerivative) {
  SignalSettings settings;
  settings.drift_correction = true;
  SignalChain chain(settings, Quantity::volume, {});
  for (int k = 0; k < 50 * 20; ++k) {
    const double t = time_of(k);
    const Processed out = chain.add(drifting_breath(t), stamp_of(k));
    // At end-inspiration the breath's own slope is 0: what is left is the drift's 1 ml/s.
    if (t > 12 && std::abs(std::fmod(t, 4.0) - 2.08) < 1e-6) {
      EXPECT_NEAR(out.flow_ml_s, 0, 0.1);
    }
  }
}

TEST(SignalChain, CalibratesIntegratesAFlowAndTakesItAsTheDerivative) {
  SignalChain chain({}, Quantity::flow, Calibration{0.1, -5});  // raw 1050 = 100 ml/s
  Processed out;
  for (int k = 0; k <= 50; ++k) out = chain.add(1050, stamp_of(k));
  EXPECT_NEAR(out.volume_ml, 100, 1e-9);
  EXPECT_NEAR(out.flow_ml_s, 100, 1e-9);
  EXPECT_EQ(out.quality, 0u);
}

TEST(SignalChain, IsSettledOnlyOnceTheDerivativesWindowIsFull) {
  SignalSettings settings;
  settings.derivative_window = 9;
  SignalChain volume(settings, Quantity::volume, {});
  for (int k = 0; k < 8; ++k) EXPECT_FALSE(volume.add(k, stamp_of(k)).settled) << k;
  EXPECT_TRUE(volume.add(8, stamp_of(8)).settled);
  volume.restart();  // a reconnect: the window fills again
  for (int k = 100; k < 108; ++k) EXPECT_FALSE(volume.add(k, stamp_of(k)).settled) << k;
  EXPECT_TRUE(volume.add(108, stamp_of(108)).settled);
  // A flow device measures v' itself: settled from the first value.
  SignalChain flow(settings, Quantity::flow, {});
  EXPECT_TRUE(flow.add(1, stamp_of(0)).settled);
}

TEST(SignalChain, FlagsValuesOutsideTheRangeAndNonFiniteOnes) {
  SignalSettings settings;
  settings.volume_min_ml = -100;
  settings.volume_max_ml = 1000;
  SignalChain chain(settings, Quantity::volume, Calibration{2, 0});
  EXPECT_EQ(chain.add(400, stamp_of(0)).quality, 0u);  // 800 ml
  EXPECT_EQ(chain.add(501, stamp_of(1)).quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
  EXPECT_EQ(chain.add(-51, stamp_of(2)).quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
  const Processed nan = chain.add(std::numeric_limits<double>::quiet_NaN(), stamp_of(3));
  EXPECT_EQ(nan.quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
  EXPECT_TRUE(std::isfinite(nan.volume_ml) && std::isfinite(nan.flow_ml_s));
}

// Readers compute in float (the model's a1·v + a2·v' + a3): 1e39 ml is finite as a double but
// not as a float, so it is out of range whatever range_ml allows.
TEST(SignalChain, FlagsValuesBeyondFloatsRangeWhateverTheRange) {
  SignalSettings settings;
  settings.volume_min_ml = -1e300;
  settings.volume_max_ml = 1e300;
  SignalChain chain(settings, Quantity::volume, Calibration{1, 0});
  EXPECT_EQ(chain.add(3e38, stamp_of(0)).quality, 0u);
  EXPECT_EQ(chain.add(1e39, stamp_of(1)).quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
  EXPECT_EQ(chain.add(-1e39, stamp_of(2)).quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
  // From 3e38 to -3e38 in 20 ms: v' of -3e40 ml/s cannot be a float either.
  SignalChain steep(settings, Quantity::volume, Calibration{1, 0});
  steep.add(3e38, stamp_of(0));
  EXPECT_EQ(steep.add(-3e38, stamp_of(1)).quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
  EXPECT_TRUE(finite_as_float(3.4e38));
  EXPECT_FALSE(finite_as_float(3.5e38));
  EXPECT_FALSE(finite_as_float(std::numeric_limits<double>::quiet_NaN()));
}

}  // namespace
}  // namespace tidal::services::spirometry
