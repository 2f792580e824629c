#include "services/render/window.hpp"

#include <fmt/format.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace tidal::services::render {

namespace {

std::string last_glfw_error;

// What the mouse and keys are doing between frames.
struct Controls {
  RenderService* service = nullptr;
  int dragging = -1;    // the mouse button held, -1: none
  double x = 0, y = 0;  // the cursor, as the last motion event had it
  bool seen_cursor = false;
  bool screenshot = false;
};

Controls& controls_of(GLFWwindow* window) {
  return *static_cast<Controls*>(glfwGetWindowUserPointer(window));
}

void on_button(GLFWwindow* window, int button, int action, int) {
  Controls& c = controls_of(window);
  c.dragging = action == GLFW_PRESS ? button : -1;
  // Not glfwGetCursorPos after the first motion: it asks the display where the pointer is now,
  // past the motion events still queued behind this press, and their movement would be lost.
  if (!c.seen_cursor) glfwGetCursorPos(window, &c.x, &c.y);
}

// Left drag orbits, right or middle drag pans (docs/rendering.md "Keys and mouse").
void on_move(GLFWwindow* window, double x, double y) {
  Controls& c = controls_of(window);
  const double dx = x - c.x, dy = y - c.y;
  c.x = x, c.y = y;
  c.seen_cursor = true;
  Camera& camera = c.service->camera();
  if (c.dragging == GLFW_MOUSE_BUTTON_LEFT) {
    camera.azimuth_deg -= 0.4 * dx;
    camera.elevation_deg = std::clamp(camera.elevation_deg + 0.4 * dy, -89.0, 89.0);
  } else if (c.dragging >= 0) {
    const double mm_per_pixel = 0.0015 * camera.distance_mm;
    camera.target_mm += (-dx * camera.right() + dy * camera.up()) * mm_per_pixel;
  }
}

void on_scroll(GLFWwindow* window, double, double y) {
  Camera& camera = controls_of(window).service->camera();
  camera.distance_mm = std::clamp(camera.distance_mm * std::pow(0.9, y), 50.0, 20000.0);
}

// Up/down: level ±20 HU; left/right: width ×/÷ 1.1; 1–4: presets; S: screenshot; Q, Esc: quit.
void on_key(GLFWwindow* window, int key, int, int action, int) {
  if (action == GLFW_RELEASE) return;
  Controls& c = controls_of(window);
  RenderService& service = *c.service;
  CtWindow w = service.window();
  const auto level_width = [&] {
    service.set_window(w, fmt::format("{:.0f}/{:.0f}", w.level_hu, w.width_hu));
  };
  if (key == GLFW_KEY_UP) w.level_hu += 20, level_width();
  if (key == GLFW_KEY_DOWN) w.level_hu -= 20, level_width();
  if (key == GLFW_KEY_RIGHT) w.width_hu *= 1.1f, level_width();
  if (key == GLFW_KEY_LEFT) w.width_hu = std::max(10.0f, w.width_hu / 1.1f), level_width();
  if (key >= GLFW_KEY_1 && key < GLFW_KEY_1 + int(window_presets().size())) {
    const WindowPreset& preset = window_presets()[std::size_t(key - GLFW_KEY_1)];
    service.set_window(preset.window, std::string(preset.name));
  }
  if (key == GLFW_KEY_S) c.screenshot = true;
  if (key == GLFW_KEY_Q || key == GLFW_KEY_ESCAPE) glfwSetWindowShouldClose(window, GLFW_TRUE);
}

// The eye size that fills a framebuffer of `size` in `mode`.
glm::ivec2 eye_size_for(StereoMode mode, glm::ivec2 size) {
  if (mode == StereoMode::side_by_side) size.x /= 2;
  if (mode == StereoMode::top_bottom) size.y /= 2;
  return glm::max(size, glm::ivec2(16));
}

GLFWwindow* open_window(const RenderOptions& options) {
  glfwSetErrorCallback([](int, const char* text) { last_glfw_error = text; });
  if (!glfwInit())
    throw GlError(
        fmt::format("no display for --window ({}): run with --offscreen --out DIR, "
                    "or on a display (xvfb-run for a virtual one)",
                    last_glfw_error));
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 4);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 5);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  glfwWindowHint(GLFW_STEREO, options.stereo == StereoMode::quad);
  const glm::ivec2 size = picture_size(options.stereo, options.eye_size);
  GLFWwindow* window = glfwCreateWindow(size.x, size.y, "tidal-render", nullptr, nullptr);
  if (window == nullptr) {
    glfwTerminate();
    if (options.stereo == StereoMode::quad)
      throw GlError(
          fmt::format("--stereo quad: the display has no stereo (quad-buffered) "
                      "visual ({}): use a stereo-capable display and driver, or "
                      "--stereo side-by-side, interlaced or anaglyph",
                      last_glfw_error));
    throw GlError(
        fmt::format("the display gives no OpenGL 4.5 core window ({}): use a driver "
                    "with OpenGL 4.5, or --offscreen",
                    last_glfw_error));
  }
  glfwMakeContextCurrent(window);
  glfwSwapInterval(0);  // as fast as the renderer goes; the frame rate is measured
  return window;
}

}  // namespace

int run_window(RenderOptions options, const WindowRun& run, const std::atomic<bool>& stop) {
  std::filesystem::create_directories(run.screenshots);
  GLFWwindow* window = open_window(options);
  try {
    require_gl_45("use a driver with OpenGL 4.5, or --offscreen");
    RenderService service(options);
    Controls controls{.service = &service};
    glfwSetWindowUserPointer(window, &controls);
    glfwSetMouseButtonCallback(window, on_button);
    glfwSetCursorPosCallback(window, on_move);
    glfwSetScrollCallback(window, on_scroll);
    glfwSetKeyCallback(window, on_key);
    fmt::print("tidal-render: ready, window on {}, {} {}×{} per eye\n", describe_gl(),
               name_of(options.stereo), options.eye_size.x, options.eye_size.y);
    std::fflush(stdout);
    int screenshots = 0;
    while (!glfwWindowShouldClose(window) && !stop &&
           (run.frames == 0 || service.frames() < std::uint64_t(run.frames))) {
      glfwPollEvents();
      glm::ivec2 framebuffer;
      glfwGetFramebufferSize(window, &framebuffer.x, &framebuffer.y);
      service.set_eye_size(eye_size_for(options.stereo, framebuffer));
      service.frame(0);
      if (controls.screenshot) {
        controls.screenshot = false;
        const auto path = run.screenshots / fmt::format("screenshot-{:03d}.png", screenshots++);
        volume::write_png(
            path, read_picture(0, service.picture_size(),
                               options.stereo == StereoMode::quad ? GL_BACK_LEFT : GL_BACK));
        fmt::print("tidal-render: screenshot {}\n", path.string());
        std::fflush(stdout);
      }
      glfwSwapBuffers(window);
    }
    fmt::print(stderr, "tidal-render: closed after {} frames, last field seq {}\n",
               service.frames(), service.field_seq());
  } catch (...) {
    glfwDestroyWindow(window);
    glfwTerminate();
    throw;
  }
  glfwDestroyWindow(window);
  glfwTerminate();
  return 0;
}

}  // namespace tidal::services::render
