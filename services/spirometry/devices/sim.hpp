// `sim`: a seeded breathing generator, paced in real time (docs/spirometry.md). Each breath
// draws its own period and amplitude around the configured means; white noise and a linear
// drift are added. The values depend on the seed and the sample index only, never on timing.
#pragma once

#include <chrono>
#include <random>

#include "services/spirometry/config.hpp"
#include "services/spirometry/device.hpp"

namespace tidal::services::spirometry {

class SimGenerator {
 public:
  explicit SimGenerator(const SimSettings& settings);
  // The volume [ml] of the next sample, at time index / rate_hz.
  double next();
  // The breaths begun so far, and the last one's amplitude and period (for tests).
  int breaths() const { return breaths_; }
  double amplitude_ml() const { return amplitude_ml_; }
  double period_s() const { return period_s_; }

 private:
  void begin_breath();

  SimSettings settings_;
  std::mt19937_64 random_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::uint64_t index_ = 0;
  double breath_start_s_ = 0;
  double amplitude_ml_ = 0;
  double period_s_ = 0;
  int breaths_ = 0;
};

class SimDevice : public Device {
 public:
  explicit SimDevice(const SimSettings& settings);
  void open() override;
  Result<std::optional<Reading>> read(std::chrono::milliseconds timeout) override;
  void close() noexcept override {}
  std::string describe() const override;
  std::string source() const override { return "sim"; }
  Quantity quantity() const override { return Quantity::volume; }
  double rate_hz() const override { return settings_.rate_hz; }

 private:
  SimSettings settings_;
  SimGenerator generator_;
  std::chrono::steady_clock::time_point next_due_{};
};

}  // namespace tidal::services::spirometry
