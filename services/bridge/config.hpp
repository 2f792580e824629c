// tidal-bridge's TOML file: the DDS side ([dds]) and the topics it bridges, each out of the
// bus onto DDS ([[out]]) or into the bus from DDS ([[in]]). Every key: README.md.
//
//   const BridgeConfig config = load_config("host-a.toml");   // throws ConfigError
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "config/toml_section.hpp"
#include "msg/descriptor.hpp"

namespace tidal::services::bridge {

using config::ConfigError;

enum class Direction { Out, In };  // Out: bus → DDS; In: DDS → bus

// The DDS QoS of a topic, chosen by what the topic carries (ROS 2 names in the comments).
enum class Delivery {
  Stream,    // 1 kHz and other streams: best effort, keep last `depth` (sensor data)
  Reliable,  // every sample matters (the surrogate): reliable, keep last `depth`
  Latched,   // the last sample, for late joiners too: reliable, transient local, keep last 1
};

struct BridgedTopic {
  std::string topic;  // the ROS 2 name, also the bus name before TIDAL_REMAP/TIDAL_NAMESPACE
  const msg::Descriptor* type = nullptr;
  Direction direction = Direction::Out;
  Delivery delivery = Delivery::Stream;
  std::int32_t depth = 1;  // history depth (keep last)
};

// How the bridge's DDS participant finds the other hosts.
struct DdsSettings {
  std::uint32_t domain_id = 0;           // ROS_DOMAIN_ID of the ROS 2 side
  std::vector<std::string> peers;        // unicast discovery of these addresses; empty: multicast
  std::string network_interface;         // empty: Cyclone chooses
  std::filesystem::path cyclone_config;  // more Cyclone XML, applied last; empty: none
};

struct BridgeConfig {
  std::filesystem::path file;
  DdsSettings dds;
  std::vector<BridgedTopic> topics;
};

// The delivery a type gets unless the file says otherwise: latched for ModelInfo and
// ProcessStatus, reliable for SurrogateSample, a stream for everything else.
Delivery default_delivery(const msg::Descriptor& type);
// The history depth of a delivery unless the file says otherwise: 5, 50 and 1.
std::int32_t default_depth(Delivery delivery);
const char* delivery_name(Delivery delivery);  // "stream", "reliable", "latched"

// Reads and checks the whole file. Throws ConfigError naming the file, line, table and key:
// a missing or unknown key, a type that is not a message, MotionField (bridge the surrogate
// instead), a topic twice (in both directions would loop), no topic at all.
BridgeConfig load_config(const std::filesystem::path& file);

// The Cyclone DDS configuration these settings ask for (XML fragments and file URIs, comma
// separated, as CYCLONEDDS_URI holds them), after `environment` (CYCLONEDDS_URI's value, or
// empty). Empty when neither the settings nor the environment ask for anything.
std::string cyclone_configuration(const DdsSettings& dds, const std::string& environment);

}  // namespace tidal::services::bridge
