// tidal-igtlink's configuration file (TOML, services/igtlink/README.md): parsed and validated in
// one go. Every error names the file, line and column, the key, and what to write.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "config/toml_section.hpp"

namespace tidal::services::igtlink {

using config::ConfigError;

// OpenIGTLink's device names are at most 20 bytes (the header's field).
inline constexpr std::size_t kMaxDeviceName = 20;

struct IgtlinkConfig {
  std::filesystem::path file;                    // where it was read from, for messages
  std::string address = "0.0.0.0";               // where to listen: every interface, as PLUS does
  int port = 18944;                              // Slicer's OpenIGTLinkIF default; 0: any free port
  std::string needle_topic = "/haptics/needle";  // NeedleState in
  std::string surrogate_topic = "/breathing/surrogate";  // SurrogateSample in
  double rate_hz = 100;  // the most messages of each kind a second, to each client
  int max_clients = 8;   // more are refused (connected, then closed)
  std::string needle_name = "NeedleToReference";  // TRANSFORM device name (PLUS: <From>To<To>)
  std::string breathing_name = "BreathingState";  // STRING device name
  double pause_flow_ml_s = 10;  // |v'| below this: phase=pause, else inhale or exhale
};

// Reads and checks the whole file. Throws ConfigError.
IgtlinkConfig load_config(const std::filesystem::path& file);

}  // namespace tidal::services::igtlink
