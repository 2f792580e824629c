// tidal-render (services/render) as a real process on EGL surfaceless (llvmpipe): PNG frames and
// their video, /render/stats, each frame's field_seq against what tidal-haptics used at that
// moment, the HUD's extrapolation warning in pixels, and its errors; under Xvfb its window, driven
// by real X events (xdotool): mouse orbit, pan and zoom, the CT window's keys, presets, closing.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <thread>

#include "base/clock.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/frame_stats.hpp"
#include "msg/motion_field.hpp"
#include "msg/needle_state.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"
#include "support/render_patient.hpp"
#include "volume/patient.hpp"
#include "volume/picture.hpp"

namespace tidal {
namespace {

using namespace std::chrono_literals;
using testing::ChildProcess;

class RenderService : public testing::PrivateDomain {
 protected:
  static void SetUpTestSuite() {
    ::setenv("LP_NUM_THREADS", "2", 0);
    patient_ = new testing::RenderPatient();
  }
  static void TearDownTestSuite() { delete patient_; }

  void SetUp() override {
    PrivateDomain::SetUp();
    folder_ = std::filesystem::temp_directory_path() / fmt::format("tidal-render-{}", domain_);
    std::filesystem::create_directories(folder_);
    volume::PatientPackage package;
    package.ct = patient_->ct;
    package.labels = patient_->labels;
    package.meta.volume_min_ml = 0;
    package.meta.volume_max_ml = patient_->patient.breathing.tidal_volume_ml;
    package.meta.provenance = "render_service test: phantom patient 1, 64³";
    volume::write_patient(folder_ / "patient.vdb", package);
  }
  void TearDown() override {
    fields_.reset();
    std::filesystem::remove_all(folder_);
    PrivateDomain::TearDown();
  }

  std::uint64_t publish(const testing::RenderPatient::Field& field, double volume_ml,
                        std::uint32_t flags = 0) {
    if (!fields_)
      fields_ = std::make_unique<bus::Publisher<msg::MotionField>>(
          "/model/field",
          bus::PublisherOptions{.slots = 8, .trailing_capacity = field.values.size()});
    auto loan = fields_->loan();
    loan->header.seq = fields_->published() + 1;
    loan->header.stamp_ns = realtime_ns();
    loan->volume_ml = volume_ml;
    loan->flags = flags;
    for (int a = 0; a < 3; ++a) {
      loan->size[a] = std::uint32_t(field.geometry.size[a]);
      loan->spacing_mm[a] = field.geometry.spacing_mm[a];
      loan->origin_mm[a] = field.geometry.origin_mm[a];
    }
    loan->direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    EXPECT_TRUE(loan->displacement_mm.resize(field.values.size()));
    std::copy(field.values.begin(), field.values.end(), loan->displacement_mm.data());
    const std::uint64_t seq = loan->header.seq;
    fields_->publish(std::move(loan));
    return seq;
  }

  std::vector<std::string> render_args(std::vector<std::string> more) {
    std::vector<std::string> args{TIDAL_RENDER_EXE, "--patient", (folder_ / "patient.vdb").string(),
                                  "--offscreen",    "--out",     (folder_ / "frames").string()};
    args.insert(args.end(), more.begin(), more.end());
    return args;
  }

  static testing::RenderPatient* patient_;
  std::filesystem::path folder_;
  std::unique_ptr<bus::Publisher<msg::MotionField>> fields_;
};
testing::RenderPatient* RenderService::patient_ = nullptr;

// Reads every sample of `subscriber` into `seen` until `child` exits; returns its exit code.
template <typename T>
int collect_until_exit(ChildProcess& child, bus::Subscriber<T>& subscriber, std::vector<T>& seen,
                       const std::function<void()>& meanwhile = {}) {
  for (;;) {
    while (auto sample = subscriber.next()) seen.push_back(*sample);
    if (meanwhile) meanwhile();
    if (const auto code = child.wait_for(2ms)) {
      while (auto sample = subscriber.next()) seen.push_back(*sample);
      return *code;
    }
  }
}

TEST_F(RenderService, WritesPngFramesAndPublishesTheirStats) {
  const std::uint64_t seq = publish(patient_->field(patient_->exhale), 0);
  bus::Subscriber<msg::FrameStats> stats{"/render/stats"};
  ChildProcess render(
      render_args({"--frames", "3", "--size", "96x64", "--stereo", "side-by-side"}));
  std::vector<msg::FrameStats> seen;
  ASSERT_EQ(collect_until_exit(render, stats, seen), 0);
  for (int frame = 0; frame < 3; ++frame) {
    const volume::Picture picture =
        volume::read_png(folder_ / "frames" / fmt::format("frame-{:04d}.png", frame));
    EXPECT_EQ(picture.width, 192);
    EXPECT_EQ(picture.height, 64);
  }
  EXPECT_FALSE(std::filesystem::exists(folder_ / "frames" / "frame-0003.png"));
  ASSERT_FALSE(seen.empty());
  for (const msg::FrameStats& frame : seen) {
    EXPECT_EQ(frame.field_seq, seq);
    EXPECT_EQ(frame.width, 192u);
    EXPECT_TRUE(frame.stereo);
    EXPECT_GT(frame.frame_ms, 0.0);
  }
  EXPECT_EQ(seen.back().header.seq, 3u);
}

TEST_F(RenderService, WritesItsFramesAsAVideoThroughFfmpeg) {
  if (!std::filesystem::exists("/usr/bin/ffmpeg") || !std::filesystem::exists("/usr/bin/ffprobe"))
    GTEST_SKIP() << "ffmpeg is not installed (scripts/install-deps.sh lists it)";
  publish(patient_->field(patient_->exhale), 0);
  const auto result = testing::run(
      render_args({"--frames", "5", "--size", "96x64", "--stereo", "side-by-side", "--no-hud"}));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const std::filesystem::path video = folder_ / "frames" / "frames.mp4";
  EXPECT_TRUE(testing::contains(result.output, video.string() + " (5 frames at 25 fps)"))
      << result.output;
  const auto probe =
      testing::run({"/usr/bin/ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                    "-show_entries", "stream=codec_name,width,height,nb_read_frames", "-of",
                    "csv=p=0", video.string()});
  ASSERT_EQ(probe.exit_code, 0) << probe.output;
  EXPECT_EQ(probe.output, "h264,192,64,5\n");
  // Its last frame is the last PNG, but for the encoding's loss.
  const auto last =
      testing::run({"/usr/bin/ffmpeg", "-nostdin", "-v", "error", "-sseof", "-0.04", "-i",
                    video.string(), "-frames:v", "1", "-y", (folder_ / "last.png").string()});
  ASSERT_EQ(last.exit_code, 0) << last.output;
  const volume::Picture png = volume::read_png(folder_ / "frames" / "frame-0004.png");
  const volume::Picture decoded = volume::read_png(folder_ / "last.png");
  ASSERT_EQ(decoded.width, png.width);
  double difference = 0, brightness = 0;
  for (std::size_t i = 0; i < png.pixels.size(); ++i) {
    const volume::Rgb a = png.pixels[i], b = decoded.pixels[i];
    difference += std::abs(a.r - b.r) + std::abs(a.g - b.g) + std::abs(a.b - b.b);
    brightness += a.r + a.g + a.b;
  }
  difference /= 3.0 * double(png.pixels.size());
  brightness /= 3.0 * double(png.pixels.size());
  std::printf("video's last frame against the PNG: mean difference %.2f of 255 (brightness %.1f)\n",
              difference, brightness);
  EXPECT_GT(brightness, 10.0);
  EXPECT_LE(difference, 4.0);
}

TEST_F(RenderService, StoppedBySigintItsVideoHoldsEveryFrameWrittenSoFar) {
  if (!std::filesystem::exists("/usr/bin/ffmpeg") || !std::filesystem::exists("/usr/bin/ffprobe"))
    GTEST_SKIP() << "ffmpeg is not installed (scripts/install-deps.sh lists it)";
  // In a process group of its own (setsid keeps the pid), as tidal launch starts it.
  std::vector<std::string> args{"/usr/bin/setsid"};
  for (const std::string& arg : render_args({"--frames", "100000", "--size", "64x48", "--no-hud"}))
    args.push_back(arg);
  ChildProcess render(args);
  ASSERT_TRUE(render.read_line(30s).value_or("").starts_with("tidal-render: ready"));
  const std::filesystem::path frames = folder_ / "frames";
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (!std::filesystem::exists(frames / "frame-0003.png") &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(10ms);
  ASSERT_GT(render.pid(), 1);
  ::kill(-render.pid(), SIGINT);  // to the group, as a terminal's Ctrl-C or tidal launch does
  ASSERT_EQ(render.wait_for(30s), std::optional<int>(0));
  int pngs = 0;
  for (const auto& entry : std::filesystem::directory_iterator(frames))
    pngs += entry.path().extension() == ".png";
  ASSERT_GE(pngs, 4);
  const auto probe =
      testing::run({"/usr/bin/ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                    "-show_entries", "stream=nb_read_frames", "-of", "csv=p=0",
                    (frames / "frames.mp4").string()});
  ASSERT_EQ(probe.exit_code, 0) << probe.output;
  EXPECT_EQ(probe.output, fmt::format("{}\n", pngs));
}

TEST_F(RenderService, WithoutFfmpegOnPathSaysTheVideoIsSkippedAndWritesTheFrames) {
  std::vector<std::string> args{"/usr/bin/env", "PATH=" + folder_.string()};  // no ffmpeg there
  for (const std::string& arg : render_args({"--frames", "2", "--size", "64x48"}))
    args.push_back(arg);
  const auto result = testing::run(args);
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const std::string line = "tidal-render: no video " +
                           (folder_ / "frames" / "frames.mp4").string() + ": ffmpeg is not on PATH";
  EXPECT_TRUE(testing::contains(result.output, line)) << result.output;
  EXPECT_EQ(result.output.find("video"), result.output.rfind("video")) << result.output;  // once
  EXPECT_EQ(volume::read_png(folder_ / "frames" / "frame-0001.png").width, 64);
  EXPECT_FALSE(std::filesystem::exists(folder_ / "frames" / "frames.mp4"));
}

TEST_F(RenderService, EveryFramesFieldIsOneTheHapticsUsedWithinOneFieldUpdate) {
  const std::vector<testing::RenderPatient::Field> breaths{
      patient_->field(patient_->inhale), patient_->field({200, -300}),
      patient_->field(patient_->exhale), patient_->field({300, 250})};
  publish(breaths[0], 0);
  std::ofstream(folder_ / "haptics.toml")
      << "patient = \"patient.vdb\"\nrealtime_priority = 0\n[device]\nbackend = \"sim\"\n"
         "start_mm = [-60, -150, -60]\n[[device.move]]\nto_mm = [-60, -150, -60]\n"
         "pause_s = 600\n[needle]\ndirection = [0, 1, 0]\n";
  ChildProcess haptics({TIDAL_HAPTICS_EXE, "--config", (folder_ / "haptics.toml").string()});
  ASSERT_TRUE(haptics.read_line(30s).value_or("").starts_with("tidal-haptics: ready"));
  bus::Subscriber<msg::FrameStats> stats{"/render/stats"};
  bus::Subscriber<msg::NeedleState> needles{"/haptics/needle"};
  std::vector<msg::NeedleState> felt;
  std::vector<msg::FrameStats> seen;
  auto next_field = std::chrono::steady_clock::now();
  int published = 1;
  ChildProcess render(render_args({"--frames", "40", "--size", "64x64", "--no-hud"}));
  const auto meanwhile = [&] {  // fields at 50 Hz, the needle states as they come
    while (auto sample = needles.next()) felt.push_back(*sample);
    if (std::chrono::steady_clock::now() < next_field) return;
    publish(breaths[std::size_t(published++ % 4)], 0);
    next_field += 20ms;
  };
  ASSERT_EQ(collect_until_exit(render, stats, seen, meanwhile), 0);
  haptics.signal(SIGINT);
  EXPECT_EQ(haptics.wait(), 0);
  ASSERT_GE(seen.size(), 30u);
  ASSERT_GT(published, 5);
  std::set<std::uint64_t> used;  // every field the haptics used
  for (const msg::NeedleState& state : felt) used.insert(state.field_seq);
  int checked = 0;
  for (const msg::FrameStats& frame : seen) {
    // What the haptics felt last before this frame took its field.
    const msg::NeedleState* before = nullptr;
    for (const msg::NeedleState& state : felt)
      if (state.header.stamp_ns <= frame.header.stamp_ns) before = &state;
    // A haptic loop that did not tick in the last 5 ms (descheduled) says nothing about now.
    if (before == nullptr || before->header.stamp_ns + 5'000'000u < frame.header.stamp_ns) continue;
    EXPECT_TRUE(used.count(frame.field_seq)) << "frame " << frame.header.seq;
    EXPECT_GE(frame.field_seq, before->field_seq) << "frame " << frame.header.seq;
    EXPECT_LE(frame.field_seq, before->field_seq + 1) << "frame " << frame.header.seq;
    ++checked;
  }
  EXPECT_GE(checked, 20);
  std::set<std::uint64_t> fields_seen;
  for (const msg::FrameStats& frame : seen) fields_seen.insert(frame.field_seq);
  EXPECT_GE(fields_seen.size(), 3u);  // the frames followed the breathing
}

// Pixels of the HUD's warning red in the HUD's corner of a picture.
int warning_pixels(const volume::Picture& picture) {
  int count = 0;
  for (int y = 0; y < 150 && y < picture.height; ++y)
    for (int x = 0; x < 320 && x < picture.width; ++x) {
      const volume::Rgb p = picture.at(x, y);
      count += p.r > 200 && p.g < 50 && p.b < 50;
    }
  return count;
}

TEST_F(RenderService, TheHudWarnsInRedWhileTheModelExtrapolates) {
  const auto field = patient_->field(patient_->exhale);
  int counts[2] = {0, 0};
  for (const bool flagged : {false, true}) {
    publish(field, flagged ? 1200 : 0, flagged ? msg::MotionField::FLAG_EXTRAPOLATED : 0);
    const auto result = testing::run(render_args({"--size", "340x240"}));
    ASSERT_EQ(result.exit_code, 0) << result.output;
    counts[flagged] = warning_pixels(volume::read_png(folder_ / "frames" / "frame-0000.png"));
  }
  std::printf("warning-red pixels in the HUD: %d without the flag, %d with it\n", counts[0],
              counts[1]);
  EXPECT_EQ(counts[0], 0);
  EXPECT_GT(counts[1], 3000);
}

TEST_F(RenderService, ALookFileRecoloursTheLabelsItNamesAndABadOneIsOneLine) {
  // The skin opaque green: the picture is the body's silhouette in green.
  std::ofstream(folder_ / "look.toml") << "[label.body]\ncolour = [0, 1, 0]\nopacity_mm = 1\n";
  const auto result = testing::run(
      render_args({"--size", "64x48", "--no-hud", "--look", (folder_ / "look.toml").string()}));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  const volume::Picture picture = volume::read_png(folder_ / "frames" / "frame-0000.png");
  const volume::Rgb centre = picture.at(32, 24);
  EXPECT_EQ(centre.r, 0);
  EXPECT_GT(centre.g, 80);
  EXPECT_EQ(centre.b, 0);
  std::ofstream(folder_ / "bad.toml") << "[label.liver]\nopacity_mm = 2\n";
  const auto bad =
      testing::run(render_args({"--look", (folder_ / "bad.toml").string(), "--size", "64x48"}));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_TRUE(testing::contains(bad.output, (folder_ / "bad.toml").string() + ":2:")) << bad.output;
  EXPECT_TRUE(testing::contains(bad.output, "opacity_mm")) << bad.output;
  EXPECT_EQ(std::count(bad.output.begin(), bad.output.end(), '\n'), 1) << bad.output;
}

TEST_F(RenderService, BadUsageAndMissingFilesAreOneLineErrors) {
  const auto bad_size = testing::run(render_args({"--size", "64by64"}));
  EXPECT_EQ(bad_size.exit_code, 2);
  EXPECT_TRUE(testing::contains(bad_size.output, "--size")) << bad_size.output;
  const auto bad_mode = testing::run(render_args({"--stereo", "wiggle"}));
  EXPECT_EQ(bad_mode.exit_code, 2);
  EXPECT_TRUE(testing::contains(bad_mode.output, "side-by-side")) << bad_mode.output;
  const auto quad = testing::run(render_args({"--stereo", "quad"}));
  EXPECT_EQ(quad.exit_code, 2);
  EXPECT_TRUE(testing::contains(quad.output, "stereo visual")) << quad.output;
  const auto missing = testing::run({TIDAL_RENDER_EXE, "--patient", (folder_ / "none.vdb").string(),
                                     "--offscreen", "--out", folder_.string()});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_TRUE(testing::contains(missing.output, "none.vdb")) << missing.output;
  EXPECT_EQ(std::count(missing.output.begin(), missing.output.end(), '\n'), 1) << missing.output;
}

// A virtual display for the test's processes (Xvfb picks a free number), gone with the test.
class VirtualDisplay {
 public:
  VirtualDisplay()
      : xvfb_({"/usr/bin/Xvfb", "-displayfd", "1", "-screen", "0", "640x480x24", "-nolisten",
               "tcp"}) {
    const std::string number = xvfb_.read_line(20s).value_or("");
    if (!number.empty()) ::setenv("DISPLAY", (":" + number).c_str(), 1);
    ok_ = !number.empty();
  }
  ~VirtualDisplay() {
    ::unsetenv("DISPLAY");
    xvfb_.signal(SIGTERM);
    xvfb_.wait_for(5s);
  }
  bool ok() const { return ok_; }

 private:
  ChildProcess xvfb_;
  bool ok_ = false;
};

TEST_F(RenderService, AWindowUnderXvfbTakesTheOffscreenPictureAsItsScreenshotAndClosesOnSigint) {
  publish(patient_->field(patient_->exhale), 0);
  const std::vector<std::string> view{"--size",   "128x96",    "--stereo", "anaglyph",
                                      "--no-hud", "--azimuth", "20"};
  ASSERT_EQ(testing::run(render_args(view)).exit_code, 0);
  const volume::Picture offscreen = volume::read_png(folder_ / "frames" / "frame-0000.png");
  VirtualDisplay display;
  ASSERT_TRUE(display.ok());
  std::vector<std::string> args{TIDAL_RENDER_EXE, "--patient", (folder_ / "patient.vdb").string(),
                                "--window",       "--out",     (folder_ / "shots").string()};
  args.insert(args.end(), view.begin(), view.end());
  ChildProcess render(args);
  ASSERT_TRUE(render.read_line(30s).value_or("").starts_with("tidal-render: ready, window"));
  // The screenshot key, typed into the window by the X test extension.
  const auto typed = testing::run({"/usr/bin/xdotool", "search", "--sync", "--name", "tidal-render",
                                   "windowfocus", "--sync", "key", "s"});
  ASSERT_EQ(typed.exit_code, 0) << typed.output;
  const std::string shot = render.read_line(30s).value_or("");
  ASSERT_TRUE(shot.starts_with("tidal-render: screenshot")) << shot;
  render.signal(SIGINT);
  EXPECT_EQ(render.wait_for(10s), std::optional<int>(0));
  const volume::Picture screenshot = volume::read_png(folder_ / "shots" / "screenshot-000.png");
  ASSERT_EQ(screenshot.width, offscreen.width);
  ASSERT_EQ(screenshot.height, offscreen.height);
  int worst = 0;
  for (std::size_t i = 0; i < offscreen.pixels.size(); ++i) {
    const volume::Rgb a = offscreen.pixels[i], b = screenshot.pixels[i];
    worst = std::max({worst, std::abs(a.r - b.r), std::abs(a.g - b.g), std::abs(a.b - b.b)});
  }
  EXPECT_LE(worst, 1);
  // A display without a stereo visual refuses quad-buffered stereo in one line.
  std::replace(args.begin(), args.end(), std::string("anaglyph"), std::string("quad"));
  const auto quad = testing::run(args);
  EXPECT_EQ(quad.exit_code, 1);
  EXPECT_TRUE(testing::contains(quad.output, "no stereo (quad-buffered) visual")) << quad.output;
}

// tidal-render --window on a virtual display of its own, driven by real X events (xdotool,
// through the X test extension), each step ending with the S key and its screenshot.
class DrivenWindow {
 public:
  DrivenWindow(std::vector<std::string> args) : render_(std::move(args)) {
    ready_ = display_.ok() &&
             render_.read_line(30s).value_or("").starts_with("tidal-render: ready, window");
  }
  ~DrivenWindow() {
    render_.signal(SIGINT);
    render_.wait_for(10s);
  }
  bool ready() const { return ready_; }
  // xdotool's `commands` on the window (%1), then the screenshot key: the screenshot.
  volume::Picture after(const std::vector<std::string>& commands) {
    std::vector<std::string> args{"/usr/bin/xdotool", "search",      "--sync", "--name",
                                  "tidal-render",     "windowfocus", "--sync"};
    args.insert(args.end(), commands.begin(), commands.end());
    args.insert(args.end(), {"key", "s"});
    const auto typed = testing::run(args);
    EXPECT_EQ(typed.exit_code, 0) << typed.output;
    const std::string line = render_.read_line(30s).value_or("");
    const std::string prefix = "tidal-render: screenshot ";
    EXPECT_TRUE(line.starts_with(prefix)) << line;
    ++screenshots_;
    return line.starts_with(prefix) ? volume::read_png(line.substr(prefix.size()))
                                    : volume::Picture(1, 1);
  }
  int screenshots() const { return screenshots_; }
  // Types `key` and waits for the window to close: its exit code.
  std::optional<int> close_with(const std::string& key) {
    const auto typed = testing::run({"/usr/bin/xdotool", "search", "--sync", "--name",
                                     "tidal-render", "windowfocus", "--sync", "key", key});
    EXPECT_EQ(typed.exit_code, 0) << typed.output;
    return render_.wait_for(10s);
  }

 private:
  VirtualDisplay display_;  // before the window, gone after it
  ChildProcess render_;
  bool ready_ = false;
  int screenshots_ = 0;
};

// A drag with a mouse button (1 left, 2 middle, 3 right) from one window pixel to another.
std::vector<std::string> drag(int button, glm::ivec2 from, glm::ivec2 to) {
  const auto at = [](glm::ivec2 p) {
    return std::vector<std::string>{"mousemove", "--window", "%1", std::to_string(p.x),
                                    std::to_string(p.y)};
  };
  std::vector<std::string> commands = at(from);
  commands.insert(commands.end(), {"mousedown", std::to_string(button)});
  for (const std::string& part : at(to)) commands.push_back(part);
  commands.insert(commands.end(), {"mouseup", std::to_string(button)});
  return commands;
}

std::vector<std::string> repeated(std::vector<std::string> command, int times) {
  std::vector<std::string> commands;
  for (int n = 0; n < times; ++n) commands.insert(commands.end(), command.begin(), command.end());
  return commands;
}

// The patient's pixels (brighter than the black background): how many, where, how bright.
struct Silhouette {
  int pixels = 0;
  glm::dvec2 centre{0.0};
  double mean = 0, spread = 0;  // of the brightness (r + g + b) / 3
};
Silhouette silhouette_of(const volume::Picture& picture) {
  Silhouette s;
  double sum_squares = 0;
  for (int y = 0; y < picture.height; ++y)
    for (int x = 0; x < picture.width; ++x) {
      const volume::Rgb p = picture.at(x, y);
      const double brightness = (p.r + p.g + p.b) / 3.0;
      if (brightness < 3) continue;
      ++s.pixels;
      s.centre += glm::dvec2(x, y);
      s.mean += brightness;
      sum_squares += brightness * brightness;
    }
  if (s.pixels == 0) return s;
  s.centre /= double(s.pixels);
  s.mean /= s.pixels;
  s.spread = std::sqrt(std::max(0.0, sum_squares / s.pixels - s.mean * s.mean));
  return s;
}

// The largest channel difference of two pictures of one size.
int largest_difference(const volume::Picture& a, const volume::Picture& b) {
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  if (a.pixels.size() != b.pixels.size()) return 255;
  int worst = 0;
  for (std::size_t i = 0; i < a.pixels.size(); ++i) {
    const volume::Rgb p = a.pixels[i], q = b.pixels[i];
    worst = std::max({worst, std::abs(p.r - q.r), std::abs(p.g - q.g), std::abs(p.b - q.b)});
  }
  return worst;
}

class RenderWindow : public RenderService {
 protected:
  void SetUp() override {
    RenderService::SetUp();
    publish(patient_->field(patient_->exhale), 0);
  }
  // The same view offscreen at `azimuth` and `more`, for pictures the window must match (before
  // the window opens: one publisher of /render/stats at a time).
  volume::Picture offscreen(const std::string& azimuth, std::vector<std::string> more = {}) {
    std::vector<std::string> args = view_;
    args.insert(args.end(), {"--azimuth", azimuth});
    args.insert(args.end(), more.begin(), more.end());
    const auto result = testing::run(render_args(args));
    EXPECT_EQ(result.exit_code, 0) << result.output;
    return volume::read_png(folder_ / "frames" / "frame-0000.png");
  }
  std::vector<std::string> window_args() {
    std::vector<std::string> args{TIDAL_RENDER_EXE, "--patient", (folder_ / "patient.vdb").string(),
                                  "--window",       "--out",     (folder_ / "shots").string()};
    args.insert(args.end(), view_.begin(), view_.end());
    args.insert(args.end(), {"--azimuth", "20"});
    return args;
  }
  const std::vector<std::string> view_{"--size", "128x96", "--no-hud"};
};

TEST_F(RenderWindow, ALeftDragOrbitsByTheDegreesDocsRenderingMdGives) {
  // 0.4° a pixel: 50 pixels right is azimuth 20 → 0, 25 pixels down elevation 0 → 10.
  const volume::Picture expected = offscreen("0", {"--elevation", "10"});
  DrivenWindow window(window_args());
  ASSERT_TRUE(window.ready());
  const volume::Picture before = window.after({});
  const volume::Picture orbited = window.after(drag(1, {40, 30}, {90, 55}));
  std::printf("orbit: %d of 255 from before, %d from the offscreen picture at 0°, 10°\n",
              largest_difference(before, orbited), largest_difference(orbited, expected));
  EXPECT_GT(largest_difference(before, orbited), 100);
  EXPECT_LE(largest_difference(orbited, expected), 1);
  EXPECT_TRUE(std::filesystem::exists(folder_ / "shots" / "screenshot-001.png"));
}

TEST_F(RenderWindow, ARightOrMiddleDragPansThePatientWithTheMouse) {
  DrivenWindow window(window_args());
  ASSERT_TRUE(window.ready());
  const Silhouette before = silhouette_of(window.after({}));
  const Silhouette right = silhouette_of(window.after(drag(3, {60, 40}, {100, 60})));
  const Silhouette back = silhouette_of(window.after(drag(2, {100, 60}, {60, 40})));
  // The target moves 0.0015 × distance mm a pixel: at its depth 96 px span 2·tan(15°)·distance.
  const double expected = 0.0015 * 96 / (2 * std::tan(glm::radians(15.0)));
  const glm::dvec2 moved = right.centre - before.centre;
  std::printf("pan by (40, 20) px: the patient moved (%.1f, %.1f) px, %.2f a pixel expected\n",
              moved.x, moved.y, expected);
  EXPECT_NEAR(moved.x, 40 * expected, 0.3 * 40 * expected);
  EXPECT_NEAR(moved.y, 20 * expected, 0.3 * 20 * expected);
  EXPECT_NEAR(back.centre.x, before.centre.x, 0.5);
  EXPECT_NEAR(back.centre.y, before.centre.y, 0.5);
}

TEST_F(RenderWindow, TheWheelZoomsInAndOut) {
  DrivenWindow window(window_args());
  ASSERT_TRUE(window.ready());
  const Silhouette before = silhouette_of(window.after({}));
  std::vector<std::string> wheel_up{"mousemove", "--window", "%1", "64", "48"};  // over it
  for (const std::string& part : repeated({"click", "4"}, 3)) wheel_up.push_back(part);
  const Silhouette in = silhouette_of(window.after(wheel_up));
  const Silhouette out = silhouette_of(window.after(repeated({"click", "5"}, 6)));  // down
  std::printf("zoom: %d pixels of patient, %d after 3 wheel steps in, %d after 6 out\n",
              before.pixels, in.pixels, out.pixels);
  // Each step brings the camera 10 % nearer: 3 steps about (1 / 0.729)² the area.
  EXPECT_GT(in.pixels, 1.4 * before.pixels);
  EXPECT_LT(in.pixels, 2.6 * before.pixels);
  EXPECT_LT(out.pixels, 0.8 * before.pixels);
}

TEST_F(RenderWindow, TheArrowKeysMoveTheCtWindowsLevelAndWidth) {
  const volume::Picture abdomen = offscreen("20");
  DrivenWindow window(window_args());
  ASSERT_TRUE(window.ready());
  const Silhouette before = silhouette_of(window.after({}));
  const Silhouette higher = silhouette_of(window.after(repeated({"key", "Up"}, 3)));
  const Silhouette lower = silhouette_of(window.after(repeated({"key", "Down"}, 6)));
  const volume::Picture reset = window.after(repeated({"key", "Up"}, 3));
  const Silhouette wider = silhouette_of(window.after(repeated({"key", "Right"}, 3)));
  const Silhouette narrower = silhouette_of(window.after(repeated({"key", "Left"}, 6)));
  std::printf(
      "brightness %.1f, level +60 HU %.1f, -60 HU %.1f; spread %.1f, wider %.1f, "
      "narrower %.1f\n",
      before.mean, higher.mean, lower.mean, before.spread, wider.spread, narrower.spread);
  EXPECT_LT(higher.mean, before.mean - 1);  // a higher level: the same tissue darker
  EXPECT_GT(lower.mean, before.mean + 1);
  EXPECT_EQ(largest_difference(reset, abdomen), 0);  // back at 40 / 400
  EXPECT_LT(wider.spread, before.spread - 0.5);      // a wider window: less contrast
  EXPECT_GT(narrower.spread, before.spread + 0.5);
  EXPECT_EQ(window.screenshots(), 6);
}

TEST_F(RenderWindow, TheNumberKeysPickTheCtPresets) {
  const volume::Picture liver = offscreen("20", {"--preset", "liver"});
  const volume::Picture bone = offscreen("20", {"--preset", "bone"});
  DrivenWindow window(window_args());
  ASSERT_TRUE(window.ready());
  EXPECT_LE(largest_difference(window.after({"key", "2"}), liver), 1);
  EXPECT_LE(largest_difference(window.after({"key", "4"}), bone), 1);
  EXPECT_GT(largest_difference(liver, bone), 20);
}

TEST_F(RenderWindow, QOrEscapeClosesTheWindow) {
  for (const std::string key : {"q", "Escape"}) {
    DrivenWindow window(window_args());
    ASSERT_TRUE(window.ready());
    EXPECT_EQ(window.close_with(key), std::optional<int>(0)) << key;
  }
}

TEST_F(RenderService, WithoutADisplayTheWindowSaysToUseOffscreen) {
  const auto result =
      testing::run({"/usr/bin/env", "-u", "DISPLAY", "-u", "WAYLAND_DISPLAY", TIDAL_RENDER_EXE,
                    "--patient", (folder_ / "patient.vdb").string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_TRUE(testing::contains(result.output, "--offscreen")) << result.output;
  EXPECT_EQ(std::count(result.output.begin(), result.output.end(), '\n'), 1) << result.output;
}

}  // namespace
}  // namespace tidal
