// The scripted hand (backend "sim"): the demo station's trainee, and the tests' hand.
#pragma once

#include "services/haptics/config.hpp"
#include "services/haptics/device.hpp"

namespace tidal::services::haptics {

class SimDevice final : public Device {
 public:
  explicit SimDevice(SimSettings settings) : settings_(std::move(settings)) {}
  void open() override { ticks_ = 0; }
  // One reading a call: the hand's position 1 ms after the last one's.
  Result<std::optional<DeviceReading>> read() override;
  Status command_force(const glm::dvec3&, std::uint64_t) override { return {}; }
  void close() noexcept override {}
  std::string describe() const override { return "sim (scripted hand)"; }
  bool has_force() const override { return false; }

  // Where the hand is `time_s` after the start.
  glm::dvec3 position_at(double time_s) const;

 private:
  SimSettings settings_;
  std::uint64_t ticks_ = 0;
};

}  // namespace tidal::services::haptics
