#include "services/spirometry/devices/sim.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "services/spirometry/devices/paced.hpp"

namespace tidal::services::spirometry {

SimGenerator::SimGenerator(const SimSettings& settings)
    : settings_(settings), random_(settings.seed) {
  begin_breath();
}

void SimGenerator::begin_breath() {
  // Clamped so that an unlucky draw never gives a negative amplitude or a vanishing breath.
  period_s_ = settings_.period_s * std::max(0.5, 1.0 + settings_.variability * normal_(random_));
  amplitude_ml_ =
      settings_.tidal_volume_ml * std::max(0.0, 1.0 + settings_.variability * normal_(random_));
  ++breaths_;
}

double SimGenerator::next() {
  const double t_s = double(index_++) / settings_.rate_hz;
  while (t_s - breath_start_s_ >= period_s_) {
    breath_start_s_ += period_s_;
    begin_breath();
  }
  const double phase = (t_s - breath_start_s_) / period_s_;
  // 0 at end-expiration, the amplitude at end-inspiration.
  const double breath_ml = amplitude_ml_ * 0.5 * (1.0 - std::cos(2.0 * std::numbers::pi * phase));
  return breath_ml + settings_.drift_ml_min * t_s / 60.0 + settings_.noise_ml * normal_(random_);
}

SimDevice::SimDevice(const SimSettings& settings) : settings_(settings), generator_(settings) {}

void SimDevice::open() {
  next_due_ = std::chrono::steady_clock::now();
}

Result<std::optional<Reading>> SimDevice::read(std::chrono::milliseconds timeout) {
  if (!wait_until_due(next_due_, timeout)) return std::nullopt;
  next_due_ += period_of(settings_.rate_hz);
  return Reading{generator_.next(), realtime_ns(), 0};
}

std::string SimDevice::describe() const {
  return fmt::format("sim seed {} at {} Hz", settings_.seed, settings_.rate_hz);
}

}  // namespace tidal::services::spirometry
