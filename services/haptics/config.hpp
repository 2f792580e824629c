// tidal-haptics' configuration file (TOML, docs/haptics.md): parsed and validated in one go.
// Every error names the file, line and column, the table and key, and what to write.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "config/toml_section.hpp"
#include "haptic/calibration.hpp"
#include "haptic/needle.hpp"
#include "haptic/tissue.hpp"
#include "services/haptics/device.hpp"
#include "services/haptics/devices/hid.hpp"
#include "services/haptics/devices/spacenav.hpp"

namespace tidal::services::haptics {

using config::ConfigError;

// One leg of the scripted hand: to a point at a speed, then a pause there.
struct SimMove {
  glm::dvec3 to_mm{0.0};  // device frame
  double speed_mm_s = 5;
  double pause_s = 0;
};

// The demo trainee: a hand that starts at `start_mm` and follows the moves, one tick a
// reading, so that its path depends on ticks, not on wall time.
struct SimSettings {
  glm::dvec3 start_mm{0.0};
  std::vector<SimMove> moves;
  bool loop = false;  // start again after the last move (false: hold there)
};

struct TopicSettings {
  std::string topic = "/haptics/device";  // DeviceState, e.g. from `tidal play`
};

struct SerialSettings {
  std::filesystem::path port;  // /dev/ttyACM0, or a pty
  int baud = 115200;           // ignored by USB CDC and ptys
  int timeout_ms = 20;         // no state frame for this long: a fault
};

struct HapticsConfig {
  std::filesystem::path file;     // where it was read from, for messages
  std::filesystem::path patient;  // patient package: CT and labels
  std::string field_topic = "/model/field";
  std::string device_topic = "/haptics/device";
  std::string needle_topic = "/haptics/needle";
  std::string stats_topic = "/haptics/stats";
  int field_stale_ms = 100;    // no new field for this long: FLAG_FIELD_STALE
  int realtime_priority = 80;  // SCHED_FIFO priority; 0: normal priority
  int spin_us = 0;  // wake this long before each tick and spin to it (late timers, e.g. a VM)
  int reconnect_ms = 100;   // between attempts to reopen a failed device
  std::string backend;      // sim, topic, serial, hid, spacenav
  std::string device_name;  // DeviceState.device
  std::variant<SimSettings, TopicSettings, SerialSettings, HidSettings, SpacenavSettings> device;
  haptic::Calibration calibration;
  haptic::NeedleSettings needle;
  haptic::TissueTable tissues = haptic::default_tissues();
};

// Reads and checks the whole file. Throws ConfigError.
HapticsConfig load_config(const std::filesystem::path& file);

// The backend the configuration names, not yet opened.
std::unique_ptr<Device> make_device(const HapticsConfig& config);

}  // namespace tidal::services::haptics
