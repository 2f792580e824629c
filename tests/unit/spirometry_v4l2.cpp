// The v4l2 backend: marker tracking on synthetic discs (sub-pixel accuracy, noise, two blobs,
// region, edges, every frame format), the device over synthetic frames including a marker that
// leaves the image and comes back, settings checks (libv4l2 itself: spirometry_v4l2_camera.cpp).
#include "services/spirometry/devices/v4l2.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "msg/surrogate_sample.hpp"
#include "services/spirometry/config.hpp"
#include "support/readings.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::services::spirometry {
namespace {

using namespace std::chrono_literals;
using testing::read_ok;

// A marker standing still at (x, y): amplitude 0.
SyntheticMarker still_marker(double x, double y, FrameFormat format = FrameFormat::grey) {
  SyntheticMarker marker;
  marker.format = format;
  marker.rest_x_px = x;
  marker.rest_y_px = y;
  marker.amplitude_px = 0;
  return marker;
}

Frame frame_of(const SyntheticMarker& marker, std::vector<std::uint8_t>& pixels, double t_s = 0,
               std::uint64_t index = 0) {
  Frame frame;
  frame.width = marker.width;
  frame.height = marker.height;
  frame.format = marker.format;
  frame.stride_bytes = render_synthetic_frame(marker, t_s, index, pixels);
  frame.bytes = pixels;
  return frame;
}

double distance(PointPx a, PointPx b) {
  return std::hypot(a.x - b.x, a.y - b.y);
}

TEST(MarkerTracker, SubPixelCentroidOnCleanDiscs) {
  MarkerTracker tracker{CameraSettings{}};
  std::vector<std::uint8_t> pixels;
  double worst_px = 0;
  for (int k = 0; k < 25; ++k) {
    SyntheticMarker marker = still_marker(200 + k * 0.137, 150 + k * 0.291);
    marker.noise_sigma = 0;
    const MarkerFix fix = tracker.find(frame_of(marker, pixels));
    ASSERT_TRUE(fix.found) << k;
    worst_px = std::max(worst_px, distance(fix.centre, {marker.rest_x_px, marker.rest_y_px}));
  }
  EXPECT_LT(worst_px, 0.1);
  std::printf("clean discs (r = 8 px): worst centroid error %.4f px\n", worst_px);
}

TEST(MarkerTracker, SubPixelCentroidWithNoiseAndSmallDiscs) {
  MarkerTracker tracker{CameraSettings{}};
  std::vector<std::uint8_t> pixels;
  for (double radius_px : {4.0, 8.0, 15.0}) {
    double worst_px = 0;
    for (int k = 0; k < 20; ++k) {
      SyntheticMarker marker = still_marker(300.25 + k * 0.173, 200.6 - k * 0.219);
      marker.radius_px = radius_px;
      marker.noise_sigma = 4;
      marker.seed = 100 + static_cast<std::uint64_t>(k);
      const MarkerFix fix =
          tracker.find(frame_of(marker, pixels, 0, static_cast<std::uint64_t>(k)));
      ASSERT_TRUE(fix.found) << radius_px << " " << k;
      worst_px = std::max(worst_px, distance(fix.centre, {marker.rest_x_px, marker.rest_y_px}));
    }
    EXPECT_LT(worst_px, 0.1) << "radius " << radius_px;
    std::printf("noisy discs (sigma 4, r = %.0f px): worst centroid error %.4f px\n", radius_px,
                worst_px);
  }
}

TEST(MarkerTracker, EveryFrameFormatGivesTheSameCentre) {
  MarkerTracker tracker{CameraSettings{}};
  std::vector<std::uint8_t> pixels;
  std::vector<PointPx> centres;
  for (FrameFormat format : {FrameFormat::grey, FrameFormat::yuyv, FrameFormat::yuv420}) {
    const MarkerFix fix = tracker.find(frame_of(still_marker(123.4, 321.7, format), pixels));
    ASSERT_TRUE(fix.found);
    centres.push_back(fix.centre);
  }
  // Same seed, same luma: the same numbers whatever the layout around them.
  EXPECT_EQ(centres[0].x, centres[1].x);
  EXPECT_EQ(centres[0].y, centres[1].y);
  EXPECT_EQ(centres[0].x, centres[2].x);
  EXPECT_EQ(centres[0].y, centres[2].y);
  EXPECT_LT(distance(centres[0], {123.4, 321.7}), 0.1);
}

// Two discs in one grey frame: the brighter pixel of the two renderings wins.
Frame two_discs(SyntheticMarker a, SyntheticMarker b, std::vector<std::uint8_t>& pixels) {
  std::vector<std::uint8_t> other;
  Frame frame = frame_of(a, pixels);
  render_synthetic_frame(b, 0, 1, other);
  std::transform(pixels.begin(), pixels.end(), other.begin(), pixels.begin(),
                 [](std::uint8_t x, std::uint8_t y) { return std::max(x, y); });
  return frame;
}

TEST(MarkerTracker, OfTwoBlobsTakesTheOneWithMoreLight) {
  MarkerTracker tracker{CameraSettings{}};
  std::vector<std::uint8_t> pixels;
  SyntheticMarker big = still_marker(400.3, 100.8);
  big.radius_px = 9;
  SyntheticMarker small = still_marker(150.6, 300.2);
  small.radius_px = 5;
  small.peak = 255;  // brighter, but far fewer pixels: less light in all
  MarkerFix fix = tracker.find(two_discs(big, small, pixels));
  ASSERT_TRUE(fix.found);
  EXPECT_LT(distance(fix.centre, {400.3, 100.8}), 0.1);
  EXPECT_GT(fix.blob_pixels, 200);

  big.radius_px = 5;
  small.radius_px = 9;
  fix = tracker.find(two_discs(big, small, pixels));
  ASSERT_TRUE(fix.found);
  EXPECT_LT(distance(fix.centre, {150.6, 300.2}), 0.1);
}

TEST(MarkerTracker, LooksOnlyInsideTheRegionAndAnswersInImagePixels) {
  CameraSettings settings;
  settings.roi = {100, 250, 200, 150};  // holds the small disc, not the big one
  MarkerTracker tracker{settings};
  std::vector<std::uint8_t> pixels;
  SyntheticMarker big = still_marker(450.5, 100.5);
  big.radius_px = 12;
  SyntheticMarker small = still_marker(180.3, 310.9);
  small.radius_px = 5;
  const MarkerFix fix = tracker.find(two_discs(big, small, pixels));
  ASSERT_TRUE(fix.found);
  EXPECT_LT(distance(fix.centre, {180.3, 310.9}), 0.1);
}

TEST(MarkerTracker, TooFewPixelsIsNoMarker) {
  CameraSettings settings;
  settings.min_blob_pixels = 20;
  MarkerTracker tracker{settings};
  std::vector<std::uint8_t> pixels;
  SyntheticMarker speck = still_marker(320, 240);
  speck.radius_px = 1.5;
  const MarkerFix fix = tracker.find(frame_of(speck, pixels));
  EXPECT_FALSE(fix.found);
  EXPECT_GT(fix.blob_pixels, 0);
  EXPECT_LT(fix.blob_pixels, 20);
}

TEST(MarkerTracker, NothingBrightIsNoMarker) {
  MarkerTracker tracker{CameraSettings{}};
  std::vector<std::uint8_t> pixels;
  SyntheticMarker dark = still_marker(320, 240);
  dark.peak = dark.background;
  const MarkerFix fix = tracker.find(frame_of(dark, pixels));
  EXPECT_FALSE(fix.found);
  EXPECT_EQ(fix.blob_pixels, 0);
}

TEST(MarkerTracker, BlobOnTheRegionsEdgeIsNoMarker) {
  CameraSettings settings;
  settings.roi = {200, 100, 240, 280};
  MarkerTracker tracker{settings};
  std::vector<std::uint8_t> pixels;
  // Half out of the region on its left edge: its centroid would be biased, so none is given.
  MarkerFix fix = tracker.find(frame_of(still_marker(201.5, 240), pixels));
  EXPECT_FALSE(fix.found);
  EXPECT_TRUE(fix.touches_edge);
  // Half out of the image on its bottom edge (whole-image region).
  MarkerTracker whole{CameraSettings{}};
  fix = whole.find(frame_of(still_marker(320, 478), pixels));
  EXPECT_FALSE(fix.found);
  EXPECT_TRUE(fix.touches_edge);
}

TEST(SyntheticMarker, BreathesAlongItsAxis) {
  SyntheticMarker marker;
  marker.rest_x_px = 100;
  marker.rest_y_px = 200;
  marker.amplitude_px = 40;
  marker.period_s = 4;
  EXPECT_DOUBLE_EQ(synthetic_marker_centre(marker, 0).y, 200);
  EXPECT_DOUBLE_EQ(synthetic_marker_centre(marker, 2).y, 160);  // full inhale: up 40 px
  EXPECT_DOUBLE_EQ(synthetic_marker_centre(marker, 2).x, 100);
  EXPECT_NEAR(synthetic_marker_centre(marker, 4).y, 200, 1e-9);
  marker.axis = MarkerAxis::horizontal;
  EXPECT_DOUBLE_EQ(synthetic_marker_centre(marker, 1).x, 120);
  EXPECT_DOUBLE_EQ(synthetic_marker_centre(marker, 1).y, 200);
}

class V4l2Config : public testing::ScratchFolder {};

TEST(V4l2Device, MarkerThatLeavesTheImageIsFlaggedThenRecovers) {
  // One breath in 200 frames: the disc rises from y = 60 to y = -60 (out of the image) and
  // comes back. Paced at 400 fps, so the breath takes half a second.
  SyntheticMarker marker;
  marker.rest_x_px = 320;
  marker.rest_y_px = 60;
  marker.amplitude_px = 120;
  marker.period_s = 0.5;
  marker.noise_sigma = 3;
  constexpr double kFps = 400;
  CameraSettings settings;
  V4l2Device device(settings, make_synthetic_frame_source(marker, kFps));
  device.open();
  int good = 0, flagged = 0, good_after_flagged = 0;
  double last_good_raw = 0, worst_px = 0;
  for (int index = 0; index < 200; ++index) {
    const auto reading = read_ok(device, 1s);
    ASSERT_TRUE(reading) << index;
    const double true_y = synthetic_marker_centre(marker, index / kFps).y;
    if (reading->quality == 0) {
      ++good;
      if (flagged > 0) ++good_after_flagged;
      worst_px = std::max(worst_px, std::abs(reading->raw - true_y));
      last_good_raw = reading->raw;
    } else {
      EXPECT_EQ(reading->quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
      EXPECT_EQ(reading->raw, last_good_raw) << "a flagged reading holds the last good value";
      EXPECT_LT(true_y - marker.radius_px, 1.5) << "flagged while wholly inside, frame " << index;
      ++flagged;
    }
    if (true_y < 0) {
      EXPECT_NE(reading->quality, 0u) << "good while half out, frame " << index;
    }
  }
  device.close();
  EXPECT_LT(worst_px, 0.1) << "a good reading was wrong";
  EXPECT_GT(flagged, 20);
  EXPECT_GT(good_after_flagged, 20);
  std::printf("leaving marker: %d good, %d flagged, worst good error %.4f px\n", good, flagged,
              worst_px);
}

TEST(V4l2Device, SyntheticSettingBreathesInTheRegion) {
  CameraSettings settings;
  settings.synthetic = true;
  settings.pixel_format = PixelFormat::mjpeg;  // handed over as YUV420, as libv4l2 would
  settings.fps = 500;
  settings.roi = {100, 100, 200, 240};
  auto device = make_v4l2_device(settings);
  EXPECT_EQ(device->describe(), "v4l2 synthetic marker 640x480 mjpeg");
  EXPECT_EQ(device->source(), "v4l2");
  EXPECT_EQ(device->quantity(), Quantity::volume);
  EXPECT_EQ(device->rate_hz(), 500);
  device->open();
  double low = 1e9, high = -1e9;
  for (int i = 0; i < 250; ++i) {  // the first half second of a 4 s breath
    const auto reading = read_ok(*device, 1s);
    ASSERT_TRUE(reading);
    ASSERT_EQ(reading->quality, 0u) << i;
    EXPECT_GT(reading->stamp_ns, 0u);
    low = std::min(low, reading->raw);
    high = std::max(high, reading->raw);
  }
  device->close();
  // Within the region, and moving.
  EXPECT_GT(low, 100);
  EXPECT_LT(high, 340);
  EXPECT_GT(high - low, 1);
}

TEST_F(V4l2Config, SyntheticCameraFromTheConfigFile) {
  std::ofstream(file("station.toml")) << R"([device]
backend = "v4l2"
pixel_format = "grey"
fps = 500
roi = [200, 100, 240, 280]
threshold = 180
axis = "vertical"
synthetic = true
scale = -5.0
offset = 1200
)";
  const SpirometryConfig config = load_config(file("station.toml"));
  auto device = make_device(config);
  EXPECT_EQ(device->describe(), "v4l2 synthetic marker 640x480 grey");
  device->open();
  const auto reading = read_ok(*device, 1s);
  ASSERT_TRUE(reading);
  EXPECT_EQ(reading->quality, 0u);
  // At rest (frame 0) the disc sits half its amplitude (a quarter of the region's height)
  // below the region's middle: y = 100 + 279 / 2 + 280 / 8.
  EXPECT_NEAR(reading->raw, 100 + 279 / 2.0 + 280 / 8.0, 0.1);
  EXPECT_NEAR(config.calibration.apply(reading->raw), 1200 - 5 * reading->raw, 1e-9);
}

TEST(V4l2Device, NoFrameWithinTheTimeoutIsNothing) {
  V4l2Device device(CameraSettings{}, make_synthetic_frame_source(still_marker(320, 240), 1));
  device.open();
  EXPECT_TRUE(read_ok(device, 1s));                // frame 0 is due at once
  EXPECT_EQ(read_ok(device, 10ms), std::nullopt);  // frame 1 a second later
}

TEST(V4l2Device, OpenChecksSettingsFirst) {
  CameraSettings settings;
  settings.synthetic = true;
  settings.roi = {600, 0, 100, 100};
  auto device = make_v4l2_device(settings);
  try {
    device->open();
    FAIL();
  } catch (const DeviceError& error) {
    EXPECT_NE(std::string(error.what()).find("reaches outside the 640x480 image"),
              std::string::npos)
        << error.what();
  }
}

TEST(CameraSettings, DefaultsAreValid) {
  EXPECT_EQ(camera_settings_problem(CameraSettings{}), std::nullopt);
}

TEST(CameraSettings, ProblemsNameTheSetting) {
  const auto problem = [](auto change) {
    CameraSettings settings;
    change(settings);
    return camera_settings_problem(settings).value_or("");
  };
  EXPECT_NE(problem([](CameraSettings& s) { s.threshold = 255; }).find("threshold = 255"),
            std::string::npos);
  EXPECT_NE(problem([](CameraSettings& s) { s.width = 641; }).find("even width"),
            std::string::npos);
  EXPECT_EQ(problem([](CameraSettings& s) {
              s.width = 641;
              s.pixel_format = PixelFormat::grey;
            }),
            "");
  EXPECT_NE(problem([](CameraSettings& s) { s.fps = 0; }).find("fps = 0"), std::string::npos);
  EXPECT_NE(problem([](CameraSettings& s) { s.min_blob_pixels = 0; }).find("min_blob_pixels"),
            std::string::npos);
  EXPECT_NE(problem([](CameraSettings& s) {
              s.roi = {-1, 0, 10, 10};
            }).find("< 0"),
            std::string::npos);
  EXPECT_NE(problem([](CameraSettings& s) {
              s.roi = {0, 400, 10, 100};
            }).find("outside"),
            std::string::npos);
  EXPECT_NE(problem([](CameraSettings& s) {
              s.roi = {0, 0, 2, 10};
            }).find("3x3"),
            std::string::npos);
}

TEST(CameraSettings, FormatNames) {
  EXPECT_EQ(pixel_format_from_name("yuyv"), PixelFormat::yuyv);
  EXPECT_EQ(pixel_format_from_name("mjpeg"), PixelFormat::mjpeg);
  EXPECT_EQ(pixel_format_from_name("grey"), PixelFormat::grey);
  EXPECT_EQ(pixel_format_from_name("gray"), std::nullopt);
}

}  // namespace
}  // namespace tidal::services::spirometry
