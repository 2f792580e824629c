#include "services/spirometry/signal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "msg/surrogate_sample.hpp"

namespace tidal::services::spirometry {

namespace {

double seconds_between(std::uint64_t later_ns, std::uint64_t earlier_ns) {
  return (double(later_ns) - double(earlier_ns)) * 1e-9;
}

// The least-squares line through n points (x_i, y_i): y = level + slope·x at x = 0.
struct Line {
  double level = 0, slope = 0;
};
template <typename X, typename Y>
Line fit_line(std::size_t n, X x_of, Y y_of) {
  double mean_x = 0, mean_y = 0;
  for (std::size_t i = 0; i < n; ++i) {
    mean_x += x_of(i);
    mean_y += y_of(i);
  }
  mean_x /= double(n);
  mean_y /= double(n);
  double sxy = 0, sxx = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double dx = x_of(i) - mean_x;
    sxy += dx * (y_of(i) - mean_y);
    sxx += dx * dx;
  }
  const double slope = sxx > 0 ? sxy / sxx : 0;
  return {mean_y - slope * mean_x, slope};
}

}  // namespace

bool finite_as_float(double value) {
  return std::abs(value) <= std::numeric_limits<float>::max();  // false for NaN too
}

double FlowIntegrator::add(double flow_ml_s, std::uint64_t stamp_ns) {
  if (started_ && stamp_ns > last_stamp_ns_)
    volume_ml_ += 0.5 * (flow_ml_s + last_flow_ml_s_) * seconds_between(stamp_ns, last_stamp_ns_);
  started_ = true;
  last_flow_ml_s_ = flow_ml_s;
  last_stamp_ns_ = stamp_ns;
  return volume_ml_;
}

CausalDerivative::CausalDerivative(std::size_t window)
    : window_(std::clamp<std::size_t>(window, 2, kMaxWindow)) {}

double CausalDerivative::add(double volume_ml, std::uint64_t stamp_ns) {
  volume_ml_[next_] = volume_ml;
  stamp_ns_[next_] = stamp_ns;
  next_ = (next_ + 1) % window_;
  count_ = std::min(count_ + 1, window_);
  if (count_ < 2) return 0;
  // Times relative to the newest sample, in seconds: no loss of precision from epoch stamps.
  const std::size_t oldest = (next_ + window_ - count_) % window_;
  const auto at = [&](std::size_t i) { return (oldest + i) % window_; };
  const Line line = fit_line(
      count_, [&](std::size_t i) { return seconds_between(stamp_ns_[at(i)], stamp_ns); },
      [&](std::size_t i) { return volume_ml_[at(i)]; });
  return line.slope;
}

DriftCorrector::DriftCorrector(double hysteresis_ml, std::size_t breaths)
    : hysteresis_ml_(hysteresis_ml), breaths_(std::clamp<std::size_t>(breaths, 1, kMaxBreaths)) {}

DriftCorrector::Result DriftCorrector::add(double volume_ml, std::uint64_t stamp_ns) {
  bool moved = false;
  if (!started_) {
    started_ = true;
    extreme_ml_ = volume_ml;
    extreme_stamp_ns_ = stamp_ns;
  } else if (falling_) {
    if (volume_ml < extreme_ml_) {
      extreme_ml_ = volume_ml;
      extreme_stamp_ns_ = stamp_ns;
    } else if (volume_ml > extreme_ml_ + hysteresis_ml_) {
      trough_ml_[next_] = extreme_ml_;
      trough_stamp_ns_[next_] = extreme_stamp_ns_;
      next_ = (next_ + 1) % breaths_;
      count_ = std::min(count_ + 1, breaths_);
      const std::size_t oldest = (next_ + breaths_ - count_) % breaths_;
      const auto at = [&](std::size_t i) { return (oldest + i) % breaths_; };
      reference_stamp_ns_ = extreme_stamp_ns_;
      const Line line = fit_line(
          count_,
          [&](std::size_t i) {
            return seconds_between(trough_stamp_ns_[at(i)], reference_stamp_ns_);
          },
          [&](std::size_t i) { return trough_ml_[at(i)]; });
      level_ml_ = line.level;
      slope_ml_s_ = line.slope;
      moved = true;
      falling_ = false;
      extreme_ml_ = volume_ml;
    }
  } else if (volume_ml > extreme_ml_) {
    extreme_ml_ = volume_ml;
  } else if (volume_ml < extreme_ml_ - hysteresis_ml_) {
    falling_ = true;
    extreme_ml_ = volume_ml;
    extreme_stamp_ns_ = stamp_ns;
  }
  if (count_ == 0) return {0, 0, false};
  return {level_ml_ + slope_ml_s_ * seconds_between(stamp_ns, reference_stamp_ns_), slope_ml_s_,
          moved};
}

SignalChain::SignalChain(const SignalSettings& settings, Quantity quantity, Calibration calibration)
    : settings_(settings),
      quantity_(quantity),
      calibration_(calibration),
      derivative_(settings.derivative_window),
      drift_(settings.drift_hysteresis_ml, settings.drift_breaths) {}

Processed SignalChain::add(double raw, std::uint64_t stamp_ns) {
  const double calibrated = calibration_.apply(raw);
  if (!finite_as_float(calibrated)) return {0, 0, msg::SurrogateSample::QUALITY_OUT_OF_RANGE};
  const double volume_ml =
      quantity_ == Quantity::flow ? integrator_.add(calibrated, stamp_ns) : calibrated;
  // A flow device measures v' itself: no derivative and no delay.
  const double flow_ml_s =
      quantity_ == Quantity::flow ? calibrated : derivative_.add(volume_ml, stamp_ns);
  Processed out{volume_ml, flow_ml_s, 0, quantity_ == Quantity::flow || derivative_.settled()};
  if (settings_.drift_correction) {
    const DriftCorrector::Result baseline = drift_.add(volume_ml, stamp_ns);
    out.volume_ml -= baseline.baseline_ml;
    out.flow_ml_s -= baseline.baseline_slope_ml_s;
    if (baseline.moved) out.quality |= msg::SurrogateSample::QUALITY_DRIFT_CORRECTED;
  }
  if (!(out.volume_ml >= settings_.volume_min_ml && out.volume_ml <= settings_.volume_max_ml) ||
      !finite_as_float(out.volume_ml) || !finite_as_float(out.flow_ml_s))
    out.quality |= msg::SurrogateSample::QUALITY_OUT_OF_RANGE;
  return out;
}

void SignalChain::restart() {
  integrator_.restart();
  derivative_.restart();
}

}  // namespace tidal::services::spirometry
