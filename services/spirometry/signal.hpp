// The processing every backend shares (docs/spirometry.md "Signal processing"): calibration
// to ml or ml/s, integration of a flow, a causal derivative, baseline drift correction and a
// physiological range check. Everything here is causal (uses only samples up to now), keeps
// a fixed amount of state, never throws after construction and allocates nothing per sample.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "services/spirometry/device.hpp"

namespace tidal::services::spirometry {

// Whether `value` is finite and within float's range: what a reader computing in float (the
// model service) can take.
bool finite_as_float(double value);

using spirometer::Calibration;  // raw · scale + offset: device units to ml or ml/s

// A flow integrated to a volume by the trapezoidal rule over the samples' own stamps.
class FlowIntegrator {
 public:
  double add(double flow_ml_s, std::uint64_t stamp_ns);
  double volume_ml() const { return volume_ml_; }
  // Forgets the last sample (after a gap): the next flow starts a new trapezoid, the volume stays.
  void restart() { started_ = false; }

 private:
  bool started_ = false;
  double last_flow_ml_s_ = 0;
  std::uint64_t last_stamp_ns_ = 0;
  double volume_ml_ = 0;
};

// v' as the slope of the least-squares line through the last `window` samples (a causal
// first-order Savitzky–Golay filter, on the samples' own stamps). The slope of that line is
// exact for a straight line and, for a smooth signal, estimates v' at the window's mean time:
// the delay is (window − 1) / 2 samples, 4 samples = 80 ms for the default 9 at 50 Hz.
class CausalDerivative {
 public:
  static constexpr std::size_t kMaxWindow = 64;
  explicit CausalDerivative(std::size_t window = 9);
  // The derivative after this sample [ml/s]; 0 until two samples have come.
  double add(double volume_ml, std::uint64_t stamp_ns);
  void restart() { count_ = 0; }
  // Whether the window is full: until then the slope is over fewer samples, with less delay
  // than documented (and none at all after one sample).
  bool settled() const { return count_ == window_; }
  std::size_t window() const { return window_; }
  // The delay in samples of a steady stream: (window − 1) / 2.
  double delay_samples() const { return (double(window_) - 1) / 2; }

 private:
  std::size_t window_;
  std::array<double, kMaxWindow> volume_ml_{};
  std::array<std::uint64_t, kMaxWindow> stamp_ns_{};
  std::size_t next_ = 0;
  std::size_t count_ = 0;
};

// Baseline drift correction by end-expiration minima: a breath's trough is confirmed when the
// volume has risen `hysteresis_ml` above its running minimum (and a peak when it has fallen as
// far below its running maximum, which re-arms the trough search). The baseline is the
// least-squares line through the last `breaths` troughs, extrapolated to now, so a linear
// drift is removed exactly once two troughs have been seen.
class DriftCorrector {
 public:
  static constexpr std::size_t kMaxBreaths = 16;
  DriftCorrector(double hysteresis_ml, std::size_t breaths);
  struct Result {
    double baseline_ml = 0;          // subtract from the volume
    double baseline_slope_ml_s = 0;  // subtract from the derivative
    bool moved = false;              // a new trough moved the baseline in this sample
  };
  Result add(double volume_ml, std::uint64_t stamp_ns);
  std::size_t troughs() const { return count_; }

 private:
  double hysteresis_ml_;
  std::size_t breaths_;
  bool falling_ = true;
  double extreme_ml_ = 0;  // running minimum while falling, maximum while rising
  std::uint64_t extreme_stamp_ns_ = 0;
  bool started_ = false;
  std::array<double, kMaxBreaths> trough_ml_{};
  std::array<std::uint64_t, kMaxBreaths> trough_stamp_ns_{};
  std::size_t next_ = 0;
  std::size_t count_ = 0;
  // The current line: baseline(t) = level_ml_ + slope_ml_s_ · (t − reference_stamp_ns_).
  double level_ml_ = 0;
  double slope_ml_s_ = 0;
  std::uint64_t reference_stamp_ns_ = 0;
};

struct SignalSettings {
  std::size_t derivative_window = 9;  // samples of the causal derivative (2 … 64)
  bool drift_correction = false;
  double drift_hysteresis_ml = 100;  // rise above a minimum that confirms a trough
  std::size_t drift_breaths = 4;     // troughs the baseline line is fitted through (1 … 16)
  double volume_min_ml = -500, volume_max_ml = 3000;  // physiological range of v
};

// One device value through the whole chain. A flow is integrated to v and is itself v'
// (undelayed); a volume is differentiated.
struct Processed {
  double volume_ml = 0;
  double flow_ml_s = 0;
  std::uint32_t quality = 0;  // OUT_OF_RANGE and DRIFT_CORRECTED as found here
  bool settled = true;        // false while the derivative's window fills: v' not yet known
};

class SignalChain {
 public:
  SignalChain(const SignalSettings& settings, Quantity quantity, Calibration calibration);
  // A calibrated value that is not finite as float is flagged OUT_OF_RANGE and changes no
  // state; so is a v outside the range or a v' that is not finite as float.
  Processed add(double raw, std::uint64_t stamp_ns);
  // After a gap in the readings (a device fault): the derivative and a flow's trapezoid start
  // again, so the next window − 1 values are not settled; the integrated volume and the
  // baseline are kept.
  void restart();

 private:
  SignalSettings settings_;
  Quantity quantity_;
  Calibration calibration_;
  FlowIntegrator integrator_;
  CausalDerivative derivative_;
  DriftCorrector drift_;
};

}  // namespace tidal::services::spirometry
