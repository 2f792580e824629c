// tidal-render: the breathing patient in stereo. Flags, signals and wiring; a frame is
// render_service.cpp, the GPU volume_renderer.cpp, the window window.cpp.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <vector>

#include "program/flags.hpp"
#include "program/output.hpp"
#include "services/render/gl.hpp"
#include "services/render/render_service.hpp"
#include "services/render/window.hpp"
#include "volume/picture.hpp"

namespace {

using namespace tidal::services::render;
std::atomic<bool> stop_requested{false};

struct Run {
  bool offscreen = false, window = false;
  int frames = 0;             // 0: until stopped (a window), 1 offscreen
  std::filesystem::path out;  // PNG frames (offscreen), screenshots (window)
};

// "640x480" → {640, 480}; CLI11 has already checked the shape.
glm::ivec2 parse_size(const std::string& text) {
  const auto x = text.find('x');
  return {std::stoi(text.substr(0, x)), std::stoi(text.substr(x + 1))};
}

CLI::Validator size_check() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        const auto x = text.find('x');
        if (x != std::string::npos && x > 0 && x + 1 < text.size() &&
            text.find_first_not_of("0123456789x") == std::string::npos &&
            text.find('x', x + 1) == std::string::npos) {
          const glm::ivec2 size = parse_size(text);
          if (size.x >= 16 && size.y >= 16 && size.x <= 8192 && size.y <= 8192) return {};
        }
        return fmt::format("is {}: give WIDTHxHEIGHT in pixels per eye, 16 … 8192, e.g. 640x480",
                           text);
      },
      "WxH");
}

// --label NAME=R,G,B,OPACITY_MM: one tissue's look (colour 0..1, opacity per mm).
std::string apply_label(TransferFunction& look, const std::string& text) {
  const auto equals = text.find('=');
  float r = 0, g = 0, b = 0, opacity = 0;
  char end = 0;
  if (equals == std::string::npos ||
      std::sscanf(text.c_str() + equals + 1, "%f,%f,%f,%f%c", &r, &g, &b, &opacity, &end) != 4)
    return fmt::format("--label {}: give NAME=R,G,B,OPACITY_MM, e.g. liver=0.7,0.3,0.2,0.06", text);
  const std::string name = text.substr(0, equals);
  if (!look.set(name, {{r, g, b}, opacity}))
    return fmt::format(
        "--label {}: no label is named {} (the names of labels.json: body, liver, "
        "lung_left, spine, …, docs/phantom.md)",
        text, name);
  return {};
}

int run_offscreen(const RenderOptions& options, const Run& run) {
  OffscreenContext gl;
  require_gl_45("tidal-render --offscreen needs Mesa's llvmpipe or a GPU driver with GL 4.5");
  RenderService service(options);
  std::filesystem::create_directories(run.out);
  PictureTarget target(service.picture_size());
  fmt::print("tidal-render: ready, offscreen on {}, {} {}×{} per eye, {} frames to {}\n",
             describe_gl(), name_of(options.stereo), options.eye_size.x, options.eye_size.y,
             run.frames, run.out.string());
  std::fflush(stdout);
  double total_ms = 0;
  for (int frame = 0; frame < run.frames && !stop_requested; ++frame) {
    total_ms += service.frame(target.framebuffer()).frame_ms;
    write_png(run.out / fmt::format("frame-{:04d}.png", frame),
              read_picture(target.framebuffer(), target.size()));
  }
  fmt::print(stderr,
             "tidal-render: stopped after {} frames, {:.1f} ms a frame, last field seq {}\n",
             service.frames(), service.frames() ? total_ms / double(service.frames()) : 0.0,
             service.field_seq());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  namespace program = tidal::program;
  program::survive_lost_readers();
  RenderOptions options;
  Run run;
  std::string size = "640x480", stereo = "mono", preset = "abdomen";
  std::vector<double> cut;
  std::vector<std::string> labels;
  bool straight = false, naive = false, no_hud = false;
  CLI::App app{"tidal-render: the breathing patient in stereo, rays bent by /model/field",
               "tidal-render"};
  app.add_option("--patient", options.patient, "patient package (.vdb): CT and labels")->required();
  auto* offscreen = app.add_flag("--offscreen", run.offscreen,
                                 "render without a display (EGL surfaceless) into --out");
  app.add_flag("--window", run.window, "render into a window (GLFW; needs a display)")
      ->excludes(offscreen);
  app.add_option("--frames", run.frames,
                 "frames to render (offscreen default 1; window: until closed)")
      ->check(program::integer_in(1, 1'000'000));
  app.add_option("--out", run.out, "folder for PNG frames (offscreen) or screenshots (window)");
  app.add_option("--size", size, "pixels per eye")->check(size_check())->capture_default_str();
  app.add_option("--stereo", stereo, stereo_mode_names())
      ->capture_default_str()
      ->check([](const std::string& text) -> std::string {
        return stereo_mode_named(text) ? ""
                                       : fmt::format("is {}: give {}", text, stereo_mode_names());
      });
  app.add_option("--eye-separation", options.rig.eye_separation_mm, "mm between the eyes")
      ->check(program::number_in(0, 1000))
      ->capture_default_str();
  app.add_option("--convergence", options.rig.convergence_mm,
                 "mm from the eyes to the plane without parallax (0: the orbit centre's)")
      ->check(program::number_in(0, 100000));
  app.add_option("--azimuth", options.camera.azimuth_deg,
                 "degrees about the patient's axis (0: from anterior)");
  app.add_option("--elevation", options.camera.elevation_deg, "degrees above the axial plane")
      ->check(program::number_in(-89, 89));
  app.add_option("--distance", options.camera.distance_mm,
                 "mm from the orbit centre (default: fit the CT)")
      ->check(program::number_above(0, 100000));
  app.add_option("--preset", preset, "CT window: abdomen, liver, lung, bone")
      ->capture_default_str();
  app.add_option("--label", labels, "a tissue's look: NAME=R,G,B,OPACITY_MM (repeatable)");
  app.add_option("--step", options.rays.step_mm,
                 "mm between samples (0: the CT's smallest spacing)")
      ->check(program::number_in(0, 100));
  app.add_flag("--straight", straight, "straight rays: the reference anatomy, the field ignored");
  app.add_flag("--no-skipping", naive, "no empty-space skipping (for comparison)");
  app.add_flag("--jitter", options.rays.jitter, "jitter each ray's first sample (seeded)");
  app.add_option("--seed", options.rays.jitter_seed, "the jitter's seed");
  app.add_option("--cut", cut,
                 "cut-away plane: X,Y,Z,NX,NY,NZ (mm; removes what the normal points to)")
      ->expected(6)
      ->delimiter(',');
  app.add_flag("--no-hud", no_hud, "no heads-up display");
  app.add_option("--field-topic", options.field_topic, "MotionField topic")
      ->check(program::topic_name())
      ->capture_default_str();
  app.add_option("--needle-topic", options.needle_topic, "NeedleState topic")
      ->check(program::topic_name())
      ->capture_default_str();
  app.add_option("--stats-topic", options.stats_topic, "FrameStats topic to publish")
      ->check(program::topic_name())
      ->capture_default_str();
  try {
    app.parse(argc, argv);
    const auto window = window_preset(preset);
    if (!window)
      throw CLI::ValidationError("--preset",
                                 fmt::format("is {}: give abdomen, liver, lung or bone", preset));
    options.look.window = *window;
    options.window_name = preset;
    for (const std::string& label : labels)
      if (const std::string problem = apply_label(options.look, label); !problem.empty())
        throw CLI::ValidationError("--label", problem);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;  // --help is 0; bad usage is 2 (ARCHITECTURE §4)
  }
  options.eye_size = parse_size(size);
  options.stereo = *stereo_mode_named(stereo);
  options.fit_camera = options.camera.distance_mm == Camera{}.distance_mm;
  options.rays.bent = !straight;
  options.rays.skipping = !naive;
  options.hud = !no_hud;
  if (cut.size() == 6)
    options.rays.cut = {.enabled = true,
                        .point_mm = {cut[0], cut[1], cut[2]},
                        .normal = glm::normalize(glm::dvec3(cut[3], cut[4], cut[5]))};
  if (!run.offscreen && run.frames == 0) run.frames = 0;
  if (run.offscreen && run.frames == 0) run.frames = 1;
  if (run.offscreen && run.out.empty()) {
    fmt::print(stderr, "tidal-render: --offscreen needs --out DIR for its PNG frames\n");
    return 2;
  }
  if (run.out.empty()) run.out = ".";
  if (run.offscreen && options.stereo == StereoMode::quad) {
    fmt::print(stderr,
               "tidal-render: --stereo quad needs --window on a display with a stereo "
               "visual; offscreen, use side-by-side, top-bottom, anaglyph or interlaced\n");
    return 2;
  }
  std::signal(SIGINT, [](int) { stop_requested = true; });
  std::signal(SIGTERM, [](int) { stop_requested = true; });
  try {
    if (run.offscreen) return run_offscreen(options, run);
    return run_window(options, {.frames = run.frames, .screenshots = run.out}, stop_requested);
  } catch (const std::exception& error) {  // IoError, GlError, WindowError, bus::Error
    fmt::print(stderr, "tidal-render: {}\n", error.what());
    return 1;
  }
}
