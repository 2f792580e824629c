// tidal-haptics' spacenav backend (services/haptics/devices/spacenav.cpp) on synthetic
// spacenavd events behind its seam: the puck as a rate control, buttons, a daemon that goes
// away, and no spacenavd as a clear error through the real libspnav.
#include "services/haptics/devices/spacenav.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <deque>

namespace tidal::services::haptics {
namespace {

class QueuedEvents final : public SpacenavEvents {
 public:
  std::deque<SpaceEvent> waiting;
  bool gone = false;
  void open() override {}
  Result<bool> poll(SpaceEvent& event) override {
    if (gone) return Failed{"spacenav: spacenavd went away; reconnecting"};
    if (waiting.empty()) return false;
    event = waiting.front();
    waiting.pop_front();
    return true;
  }
  void close() noexcept override {}
};

SpaceEvent motion(int x, int y, int z) {
  SpaceEvent event;
  event.translation = {x, y, z};
  event.rotation = {9, 9, 9};  // ignored
  return event;
}

TEST(HapticsSpacenav, TheDeflectedPuckMovesTheNeedleAtItsSpeedAndLetGoItStays) {
  auto owned = std::make_unique<QueuedEvents>();
  QueuedEvents& events = *owned;
  SpacenavDevice device({.start_mm = {0, -100, 0}, .speed_mm_s = 20, .full_scale = 350},
                        std::move(owned));
  device.open();
  EXPECT_FALSE(device.has_force());
  // Half deflection along y (and beyond full scale along x, clamped): 10 and 20 mm/s.
  events.waiting = {motion(0, 0, 0), motion(700, 175, 0)};
  glm::dvec3 at(0.0);
  for (int tick = 0; tick < 1000; ++tick) {
    const auto reading = device.read();
    ASSERT_TRUE(reading && *reading);
    at = (*reading)->position_mm;
    EXPECT_EQ((*reading)->seq, std::uint64_t(tick + 1));
  }
  EXPECT_NEAR(at.x, 20, 1e-9);  // 1 s of ticks
  EXPECT_NEAR(at.y, -90, 1e-9);
  EXPECT_EQ(at.z, 0);
  events.waiting = {motion(0, 0, 0)};  // let go
  for (int tick = 0; tick < 100; ++tick) ASSERT_TRUE(device.read());
  const auto held = device.read();
  EXPECT_NEAR((*held)->position_mm.y, -90, 1e-9);
  device.open();  // reconnected: from the start again
  EXPECT_EQ((*device.read())->position_mm, glm::dvec3(0, -100, 0));
}

TEST(HapticsSpacenav, ButtonsAreBitsAndADaemonThatGoesAwayIsAFault) {
  auto owned = std::make_unique<QueuedEvents>();
  QueuedEvents& events = *owned;
  SpacenavDevice device({}, std::move(owned));
  device.open();
  SpaceEvent press;
  press.kind = SpaceEvent::Kind::button;
  press.button = 1;
  press.pressed = true;
  SpaceEvent other = press;
  other.button = 0;
  SpaceEvent release = other;
  release.pressed = false;
  events.waiting = {press, other};
  EXPECT_EQ((*device.read())->buttons, 0b11u);
  events.waiting = {release};
  EXPECT_EQ((*device.read())->buttons, 0b10u);
  events.gone = true;
  const auto gone = device.read();
  ASSERT_FALSE(gone);
  EXPECT_EQ(gone.error(), "spacenav: spacenavd went away; reconnecting");
}

// No spacenavd here: the real libspnav connects only when asked, then says what to do.
TEST(HapticsSpacenav, NoSpacenavdIsAClearError) {
  ::setenv("SPNAV_SOCKET", "/nonexistent/spnav.sock", 1);
  SpacenavDevice device({}, make_libspnav_events());
  try {
    device.open();
    FAIL() << "connected to a spacenavd at /nonexistent/spnav.sock";
  } catch (const DeviceError& error) {
    const std::string what = error.what();
    EXPECT_TRUE(what.starts_with("spacenav: ")) << what;
    EXPECT_TRUE(what.find("/nonexistent/spnav.sock") != std::string::npos ||
                what.find("no libspnav") != std::string::npos)
        << what;
  }
  ::unsetenv("SPNAV_SOCKET");
}

}  // namespace
}  // namespace tidal::services::haptics
