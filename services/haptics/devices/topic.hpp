// DeviceState read from a topic (backend "topic"): a recorded training run replayed by
// `tidal play`, or any process that stands in for a device.
#pragma once

#include "bus/subscriber.hpp"
#include "msg/device_state.hpp"
#include "services/haptics/config.hpp"
#include "services/haptics/device.hpp"

namespace tidal::services::haptics {

class TopicDevice final : public Device {
 public:
  explicit TopicDevice(const TopicSettings& settings) : states_(settings.topic) {}
  void open() override {}
  // The newest DeviceState since the last call. While the topic is absent the subscriber looks
  // for it only every 250th call (one shm_open), so that the tick makes no system call.
  Result<std::optional<DeviceReading>> read() override;
  Status command_force(const glm::dvec3&, std::uint64_t) override { return {}; }
  void close() noexcept override {}
  std::string describe() const override { return "topic " + states_.topic(); }
  bool has_force() const override { return false; }

 private:
  bus::Subscriber<msg::DeviceState> states_;
  std::uint64_t calls_ = 0;
};

}  // namespace tidal::services::haptics
