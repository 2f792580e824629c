#include "services/render/window.hpp"

#include <fmt/format.h>

namespace tidal::services::render {

int run_window(RenderOptions, const WindowRun&, const std::atomic<bool>&) {
  throw GlError("--window is not built yet: use --offscreen --out DIR");
}

}  // namespace tidal::services::render
