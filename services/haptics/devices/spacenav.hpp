// A SpaceMouse through libspnav and the spacenavd daemon (backend "spacenav"): 6-DoF input,
// no force. The puck is a rate control: deflected, the needle moves at up to `speed_mm_s` along
// that axis (translation only: a 3-axis needle has no orientation), and stays where it is when
// let go. An operating-system seam (SpacenavEvents) separates libspnav from the mapping, so
// tests hand over synthetic events.
#pragma once

#include <array>
#include <memory>
#include <string>

#include "services/haptics/device.hpp"

namespace tidal::services::haptics {

struct SpacenavSettings {
  glm::dvec3 start_mm{0.0};  // where the needle starts, device frame
  double speed_mm_s = 20;    // at full deflection
  double full_scale = 350;   // spacenavd's units at full deflection
};

// What spacenavd reports, as libspnav's spnav_event has it.
struct SpaceEvent {
  enum class Kind { motion, button } kind = Kind::motion;
  std::array<int, 3> translation{};  // x, y, z
  std::array<int, 3> rotation{};     // rx, ry, rz (not used: no needle orientation)
  int button = 0;
  bool pressed = false;
};

// Where events come from: libspnav, or a test. One thread at a time uses it.
class SpacenavEvents {
 public:
  virtual ~SpacenavEvents() = default;
  // Connects to spacenavd. Throws DeviceError saying what to check.
  virtual void open() = 0;
  // The next waiting event into `event`: true, false when none is waiting (it never waits), or
  // a failure (the daemon went away). Never throws.
  virtual Result<bool> poll(SpaceEvent& event) = 0;
  virtual void close() noexcept = 0;
};

// libspnav (spnav_open, spnav_poll_event): the socket of $SPNAV_SOCKET or /var/run/spnav.sock.
// Without TIDAL_SPACENAV its open() says the build lacks libspnav.
std::unique_ptr<SpacenavEvents> make_libspnav_events();

class SpacenavDevice final : public Device {
 public:
  SpacenavDevice(SpacenavSettings settings, std::unique_ptr<SpacenavEvents> events)
      : settings_(settings), events_(std::move(events)) {}
  // Connects; the needle starts again at start_mm.
  void open() override;
  // Takes every waiting event and moves the needle 1 ms at the newest deflection: one reading a
  // call (the loop calls once a tick), so its path depends on ticks, like the sim hand's.
  Result<std::optional<DeviceReading>> read() override;
  Status command_force(const glm::dvec3&, std::uint64_t) override { return {}; }
  void close() noexcept override { events_->close(); }
  std::string describe() const override { return "spacenav (spacenavd)"; }
  bool has_force() const override { return false; }

 private:
  SpacenavSettings settings_;
  std::unique_ptr<SpacenavEvents> events_;
  glm::dvec3 position_mm_{0.0};
  glm::dvec3 deflection_{0.0};  // the newest translation, -1 … 1 of full scale
  std::uint32_t buttons_ = 0;
  std::uint64_t reads_ = 0;
};

}  // namespace tidal::services::haptics
