#include "services/haptics/config.hpp"
#include "services/haptics/devices/serial.hpp"
#include "services/haptics/devices/sim.hpp"
#include "services/haptics/devices/topic.hpp"

namespace tidal::services::haptics {

std::unique_ptr<Device> make_device(const HapticsConfig& config) {
  if (const auto* sim = std::get_if<SimSettings>(&config.device))
    return std::make_unique<SimDevice>(*sim);
  if (const auto* topic = std::get_if<TopicSettings>(&config.device))
    return std::make_unique<TopicDevice>(*topic);
  return std::make_unique<SerialDevice>(std::get<SerialSettings>(config.device));
}

}  // namespace tidal::services::haptics
