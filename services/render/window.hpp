// tidal-render's window (GLFW 3.3; a display, real or Xvfb): the frame loop with mouse orbit,
// pan and zoom, window/level keys, a screenshot key, and a clean close on SIGINT.
#pragma once

#include <atomic>
#include <filesystem>

#include "services/render/render_service.hpp"

namespace tidal::services::render {

struct WindowRun {
  int frames = 0;  // 0: until closed
  std::filesystem::path screenshots = ".";
};

// Opens the window (throws GlError naming --offscreen when there is no display, or saying the
// display has no stereo visual for --stereo quad), renders until it is closed, `frames` are
// done or `stop` is set, and returns the exit code.
int run_window(RenderOptions options, const WindowRun& run, const std::atomic<bool>& stop);

}  // namespace tidal::services::render
