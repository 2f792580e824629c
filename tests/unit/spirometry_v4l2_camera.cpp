// The v4l2 backend's camera (services/spirometry/devices/v4l2_camera.cpp, built with
// TIDAL_V4L2) without a camera: this machine has no /dev/video*, so the real path is exercised
// up to its failing open.
#include <gtest/gtest.h>

#include <filesystem>
#include <iterator>
#include <string>

#include "services/spirometry/devices/v4l2.hpp"
#include "support/readings.hpp"

namespace tidal::services::spirometry {
namespace {

using namespace std::chrono_literals;
using testing::read_ok;

TEST(V4l2Device, WithoutTheCameraOpenSaysWhatToCheck) {
  CameraSettings settings;
  settings.device = "/dev/video-tidal-test-absent";
  auto device = make_v4l2_device(settings);
  EXPECT_EQ(device->describe(), "v4l2 /dev/video-tidal-test-absent 640x480 yuyv");
  try {
    device->open();
    FAIL() << "opened " << settings.device;
  } catch (const DeviceError& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find("v4l2 /dev/video-tidal-test-absent: cannot open (No such file"),
              std::string::npos)
        << what;
    EXPECT_NE(what.find("v4l2-ctl --list-devices"), std::string::npos) << what;
    EXPECT_NE(what.find("group video"), std::string::npos) << what;
  }
}

std::size_t open_descriptors() {
  return static_cast<std::size_t>(std::distance(
      std::filesystem::directory_iterator("/proc/self/fd"), std::filesystem::directory_iterator{}));
}

TEST(V4l2Device, FileThatIsNoCameraSaysSoAndLeavesNothingOpen) {
  CameraSettings settings;
  settings.device = "/dev/null";
  auto device = make_v4l2_device(settings);
  const std::size_t before = open_descriptors();
  try {
    device->open();
    FAIL() << "opened /dev/null as a camera";
  } catch (const DeviceError& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find("v4l2 /dev/null: is not a V4L2 device"), std::string::npos) << what;
    EXPECT_NE(what.find("v4l2-ctl --list-devices"), std::string::npos) << what;
  }
  EXPECT_EQ(open_descriptors(), before);
}

// Needs a camera at /dev/video0 (none on the build machines): streams a few frames through
// libv4l2 and tracks whatever is brightest.
TEST(V4l2Device, RealCameraStreams) {
  if (!std::filesystem::exists("/dev/video0")) GTEST_SKIP() << "no camera at /dev/video0";
  auto device = make_v4l2_device(CameraSettings{});
  device->open();
  int frames = 0;
  for (int i = 0; i < 10; ++i) frames += read_ok(*device, 1s).has_value();
  device->close();
  EXPECT_GT(frames, 0);
}

}  // namespace
}  // namespace tidal::services::spirometry
