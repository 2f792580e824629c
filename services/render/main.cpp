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
#include "services/render/config.hpp"
#include "services/render/gl.hpp"
#include "services/render/render_service.hpp"
#include "services/render/video.hpp"
#include "services/render/window.hpp"
#include "volume/picture.hpp"

namespace {

using namespace tidal::services::render;
std::atomic<bool> stop_requested{false};

struct Run {
  bool offscreen = false, window = false;
  int frames = 0;             // 0: until stopped (a window), 1 offscreen
  std::filesystem::path out;  // PNG frames and their video (offscreen), screenshots (window)
  double video_fps = 25;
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
  VideoWriter video(run.out / "frames.mp4", target.size(), run.video_fps);
  if (!video.recording()) fmt::print(stderr, "tidal-render: {}\n", video.problem());
  double total_ms = 0;
  for (int frame = 0; frame < run.frames && !stop_requested; ++frame) {
    total_ms += service.frame(target.framebuffer()).frame_ms;
    const tidal::volume::Picture picture = read_picture(target.framebuffer(), target.size());
    write_png(run.out / fmt::format("frame-{:04d}.png", frame), picture);
    if (video.recording() && !video.write(picture))
      fmt::print(stderr, "tidal-render: {}; the PNG frames go on\n", video.problem());
  }
  if (video.recording()) {  // else it said why when it stopped
    if (video.finish())
      fmt::print(stderr, "tidal-render: video {} ({} frames at {} fps)\n",
                 (run.out / "frames.mp4").string(), video.frames(), run.video_fps);
    else
      fmt::print(stderr, "tidal-render: {}\n", video.problem());
  }
  fmt::print(stderr,
             "tidal-render: stopped after {} frames, {:.1f} ms a frame, last field seq {}\n",
             service.frames(), service.frames() ? total_ms / double(service.frames()) : 0.0,
             service.field_seq());
  return 0;
}

// The flags as given; apply_flags turns them into the service's options.
struct Flags {
  RenderOptions options;
  Run run;
  std::string size = "640x480", stereo = "mono", preset = "abdomen";
  std::vector<double> cut;
  std::vector<std::string> labels;
  std::filesystem::path look;
  bool straight = false, naive = false, no_hud = false;
};

void declare_view_flags(CLI::App& app, Flags& f) {
  namespace program = tidal::program;
  app.add_option("--size", f.size, "pixels per eye")->check(size_check())->capture_default_str();
  app.add_option("--stereo", f.stereo, stereo_mode_names())
      ->capture_default_str()
      ->check([](const std::string& text) -> std::string {
        return stereo_mode_named(text) ? ""
                                       : fmt::format("is {}: give {}", text, stereo_mode_names());
      });
  app.add_option("--eye-separation", f.options.rig.eye_separation_mm, "mm between the eyes")
      ->check(program::number_in(0, 1000))
      ->capture_default_str();
  app.add_option("--convergence", f.options.rig.convergence_mm,
                 "mm from the eyes to the plane without parallax (0: the orbit centre's)")
      ->check(program::number_in(0, 100000));
  app.add_option("--azimuth", f.options.camera.azimuth_deg,
                 "degrees about the patient's axis (0: from anterior, 90: from the left)")
      ->check(program::number_in(-360, 360));
  app.add_option("--elevation", f.options.camera.elevation_deg, "degrees above the axial plane")
      ->check(program::number_in(-89, 89));
  app.add_option("--distance", f.options.camera.distance_mm,
                 "mm from the orbit centre (default: fit the CT)")
      ->check(program::number_above(0, 100000));
  app.add_option("--preset", f.preset, "CT window: abdomen, liver, lung, bone")
      ->capture_default_str();
  app.add_option("--look", f.look,
                 "a TOML file of [label.NAME] colour and opacity_mm over the default table");
  app.add_option("--label", f.labels,
                 "a tissue's look: NAME=R,G,B,OPACITY_MM (repeatable; after --look)");
  app.add_option("--step", f.options.rays.step_mm,
                 "mm between samples (0: the CT's smallest spacing)")
      ->check(program::number_in(0, 100));
  app.add_flag("--straight", f.straight, "straight rays: the reference anatomy, the field ignored");
  app.add_flag("--no-skipping", f.naive, "no empty-space skipping (for comparison)");
  app.add_flag("--jitter", f.options.rays.jitter, "jitter each ray's first sample (seeded)");
  app.add_option("--seed", f.options.rays.jitter_seed, "the jitter's seed");
  app.add_option("--cut", f.cut,
                 "cut-away plane: X,Y,Z,NX,NY,NZ (mm; removes what the normal points to)")
      ->expected(6)
      ->delimiter(',')
      ->check(program::number_in(-1e6, 1e6));
  app.add_flag("--no-hud", f.no_hud, "no heads-up display");
}

void declare_flags(CLI::App& app, Flags& f) {
  namespace program = tidal::program;
  app.add_option("--patient", f.options.patient, "patient package (.vdb): CT and labels")
      ->required();
  auto* offscreen = app.add_flag("--offscreen", f.run.offscreen,
                                 "render without a display (EGL surfaceless) into --out");
  app.add_flag("--window", f.run.window, "render into a window (GLFW; needs a display; default)")
      ->excludes(offscreen);
  app.add_option("--frames", f.run.frames,
                 "frames to render (offscreen default 1; window: until closed)")
      ->check(program::integer_in(1, 1'000'000));
  app.add_option("--out", f.run.out,
                 "folder for PNG frames and frames.mp4 (offscreen) or screenshots (window)");
  app.add_option("--video-fps", f.run.video_fps,
                 "frames per second of DIR/frames.mp4 (offscreen, with ffmpeg on PATH)")
      ->check(program::number_above(0, 1000))
      ->capture_default_str();
  declare_view_flags(app, f);
  const auto topic = [&](const char* flag, std::string& value, const char* what) {
    app.add_option(flag, value, what)->check(program::topic_name())->capture_default_str();
  };
  topic("--field-topic", f.options.field_topic, "MotionField topic");
  topic("--needle-topic", f.options.needle_topic, "NeedleState topic");
  topic("--surrogate-topic", f.options.surrogate_topic, "SurrogateSample topic (the HUD's curve)");
  topic("--stats-topic", f.options.stats_topic, "FrameStats topic to publish");
}

// The options the flags ask for; throws CLI::ValidationError naming a flag that is wrong.
void apply_flags(Flags& f) {
  RenderOptions& options = f.options;
  const auto window = window_preset(f.preset);
  if (!window)
    throw CLI::ValidationError("--preset",
                               fmt::format("is {}: give abdomen, liver, lung or bone", f.preset));
  options.look.window = *window;
  options.window_name = f.preset;
  if (!f.look.empty()) options.look = read_look(f.look, options.look);  // ConfigError: exit 1
  for (const std::string& label : f.labels)
    if (const std::string problem = apply_label(options.look, label); !problem.empty())
      throw CLI::ValidationError("--label", problem);
  options.eye_size = parse_size(f.size);
  options.stereo = *stereo_mode_named(f.stereo);
  options.fit_camera = options.camera.distance_mm == Camera{}.distance_mm;
  options.rays.bent = !f.straight;
  options.rays.skipping = !f.naive;
  options.hud = !f.no_hud;
  if (f.cut.size() == 6) {
    const glm::dvec3 normal(f.cut[3], f.cut[4], f.cut[5]);
    if (glm::length(normal) < 1e-9)
      throw CLI::ValidationError("--cut", "the normal NX,NY,NZ is zero: give a direction");
    options.rays.cut = {.enabled = true,
                        .point_mm = {f.cut[0], f.cut[1], f.cut[2]},
                        .normal = glm::normalize(normal)};
  }
  if (f.run.offscreen && f.run.frames == 0) f.run.frames = 1;
  if (f.run.offscreen && f.run.out.empty())
    throw CLI::ValidationError("--offscreen", "needs --out DIR for its PNG frames");
  if (f.run.out.empty()) f.run.out = ".";
  if (f.run.offscreen && options.stereo == StereoMode::quad)
    throw CLI::ValidationError("--stereo quad",
                               "needs --window on a display with a stereo visual; offscreen, use "
                               "side-by-side, top-bottom, anaglyph or interlaced");
}

}  // namespace

int main(int argc, char** argv) {
  tidal::program::survive_lost_readers();
  Flags flags;
  CLI::App app{"tidal-render: the breathing patient in stereo, rays bent by /model/field",
               "tidal-render"};
  declare_flags(app, flags);
  try {
    app.parse(argc, argv);
    apply_flags(flags);
  } catch (const CLI::ParseError& error) {
    const int code = app.exit(error);
    return code == 0 ? 0 : 2;  // --help is 0; bad usage is 2 (ARCHITECTURE §4)
  } catch (const tidal::config::ConfigError& error) {  // the --look file: file:line: what to do
    fmt::print(stderr, "tidal-render: {}\n", error.what());
    return 1;
  }
  std::signal(SIGINT, [](int) { stop_requested = true; });
  std::signal(SIGTERM, [](int) { stop_requested = true; });
  try {
    if (flags.run.offscreen) return run_offscreen(flags.options, flags.run);
    return run_window(flags.options, {.frames = flags.run.frames, .screenshots = flags.run.out},
                      stop_requested);
  } catch (const std::exception& error) {  // IoError, GlError, bus::Error: they say what to do
    fmt::print(stderr, "tidal-render: {}\n", error.what());
    return 1;
  }
}
