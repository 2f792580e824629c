// The spacenav backend's one operating-system seam: libspnav, talking to spacenavd over its
// socket. Built with TIDAL_SPACENAV; without it, backends.cpp gives a seam whose open() says
// the build lacks it.
#include <fmt/format.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

#include "services/haptics/devices/spacenav.hpp"

// Last: spnav.h includes Xlib.h, whose macros (Status, Bool, None ...) would rename ours.
#include <spnav.h>
#undef Status
#undef Bool
#undef None

namespace tidal::services::haptics {

namespace {

std::string socket_path() {
  const char* named = std::getenv("SPNAV_SOCKET");  // libspnav's own override
  return named != nullptr && *named != '\0' ? named : "/var/run/spnav.sock";
}

class Libspnav final : public SpacenavEvents {
 public:
  ~Libspnav() override { close(); }
  void open() override {
    close();
    if (spnav_open() == -1)
      throw DeviceError(fmt::format(
          "spacenav: cannot reach spacenavd at {} ({}): plug the SpaceMouse in and start "
          "spacenavd (package spacenavd: systemctl start spacenavd)",
          socket_path(), std::strerror(errno)));
    open_ = true;
    spnav_client_name("tidal-haptics");
  }
  Result<bool> poll(SpaceEvent& event) override {
    if (!open_ || spnav_fd() < 0) return Failed{"spacenav: spacenavd went away; reconnecting"};
    spnav_event raw;
    while (spnav_poll_event(&raw) != 0) {
      if (raw.type == SPNAV_EVENT_MOTION) {
        event.kind = SpaceEvent::Kind::motion;
        event.translation = {raw.motion.x, raw.motion.y, raw.motion.z};
        event.rotation = {raw.motion.rx, raw.motion.ry, raw.motion.rz};
        return true;
      }
      if (raw.type == SPNAV_EVENT_BUTTON) {
        event.kind = SpaceEvent::Kind::button;
        event.button = raw.button.bnum;
        event.pressed = raw.button.press != 0;
        return true;
      }  // device and configuration events: nothing for the needle
    }
    return false;
  }
  void close() noexcept override {
    if (open_) spnav_close();
    open_ = false;
  }

 private:
  bool open_ = false;
};

}  // namespace

std::unique_ptr<SpacenavEvents> make_libspnav_events() {
  return std::make_unique<Libspnav>();
}

}  // namespace tidal::services::haptics
