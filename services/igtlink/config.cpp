#include "services/igtlink/config.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "bus/names.hpp"

namespace tidal::services::igtlink {

namespace {

using config::Section;

std::string topic(const Section& s, std::string_view key, std::string fallback) {
  std::string value = s.name(key, std::move(fallback), "\"/haptics/needle\"");
  if (const std::string problem = bus::topic_error(value); !problem.empty()) s.fail(key, problem);
  return value;
}

// A device name as the OpenIGTLink header carries it: 1 to 20 printable ASCII characters.
std::string device_name(const Section& s, std::string_view key, std::string fallback) {
  std::string value = s.name(key, std::move(fallback), "\"NeedleToReference\"");
  const bool printable =
      std::all_of(value.begin(), value.end(), [](char c) { return c > ' ' && c < 0x7f; });
  if (value.size() > kMaxDeviceName || !printable)
    s.fail(key, fmt::format("is \"{}\": give 1 to {} printable ASCII characters without spaces, "
                            "e.g. \"NeedleToReference\" (OpenIGTLink's device name)",
                            value, kMaxDeviceName));
  return value;
}

}  // namespace

IgtlinkConfig load_config(const std::filesystem::path& file) {
  const toml::table root = config::read_file(
      file, "give the station's OpenIGTLink TOML (docs/multi-host.md, \"3D Slicer\")");
  IgtlinkConfig config;
  config.file = file;
  const Section top(file, root, "",
                    {"address", "port", "needle_topic", "surrogate_topic", "rate_hz", "max_clients",
                     "needle_name", "breathing_name", "pause_flow_ml_s"});
  config.address = top.name("address", config.address, "\"0.0.0.0\"");
  config.port = int(top.integer("port", config.port, 0, 65535));
  config.needle_topic = topic(top, "needle_topic", config.needle_topic);
  config.surrogate_topic = topic(top, "surrogate_topic", config.surrogate_topic);
  config.rate_hz = top.number("rate_hz", config.rate_hz, 1, 1000);
  config.max_clients = int(top.integer("max_clients", config.max_clients, 1, 256));
  config.needle_name = device_name(top, "needle_name", config.needle_name);
  config.breathing_name = device_name(top, "breathing_name", config.breathing_name);
  if (config.needle_name == config.breathing_name)
    top.fail("breathing_name", fmt::format("is \"{}\", as needle_name is: give each its own name",
                                           config.breathing_name));
  config.pause_flow_ml_s = top.number("pause_flow_ml_s", config.pause_flow_ml_s, 0, 1e6);
  return config;
}

}  // namespace tidal::services::igtlink
