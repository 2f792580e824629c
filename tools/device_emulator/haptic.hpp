// The haptic verb of tidal-device-emulator: a simulated 3-axis force-feedback device on a pty,
// speaking the serial haptic protocol (libs/haptic/serial_protocol.hpp), so that tidal-haptics'
// closed loop runs over a real serial line in tests and on a desk without the device.
#pragma once

#include <CLI/CLI.hpp>
#include <atomic>
#include <glm/glm.hpp>
#include <string>

namespace tidal::tools::device_emulator {

struct HapticOptions {
  std::string pty;
  double mass_kg = 0.1;           // moving mass of each axis
  double damping_n_s_mm = 0.005;  // the mechanism's own viscous damping
  double motor_limit_n = 8;       // per axis
  // The scripted hand: a spring-damper grip whose target goes from `from` to `to` at `speed`.
  glm::dvec3 from_mm{0.0}, to_mm{0.0};
  double speed_mm_s = 10;
  double hand_stiffness_n_mm = 0.5;
  double hand_damping_n_s_mm = 0.005;
  double report_ms = 100;  // one status line per this much simulated time
};

// Adds the verb's flags to `haptic`; `options` is filled when it parses.
void add_haptic_flags(CLI::App& haptic, HapticOptions& options);

// Serves until SIGINT/SIGTERM sets `stop`; prints "ready" once the pty is open, then a line
// per report_ms: "t_ms=… x_mm=… y_mm=… z_mm=… speed_mm_s=… energy_uj=… force_frames=…
// latency_max_ticks=… late_frames=…". Returns the exit code.
int run_haptic(const HapticOptions& options, const std::atomic<bool>& stop);

}  // namespace tidal::tools::device_emulator
