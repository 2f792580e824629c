// Which backends a build has (services/spirometry/backends.cpp): every backend the build has
// makes its device; one it lacks is an error at start-up that names the file and the backend,
// says the build lacks it and what to do.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "services/spirometry/config.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::services::spirometry {
namespace {

class Backends : public testing::ScratchFolder {
 protected:
  SpirometryConfig config(const std::string& text) {
    std::ofstream(file("station.toml")) << text;
    return load_config(file("station.toml"));
  }
  // make_device's ConfigError, or "" when it made the device.
  std::string lack_of(const std::string& text) {
    try {
      make_device(config(text));
      return {};
    } catch (const ConfigError& error) {
      return error.what();
    }
  }
};

const char* const kModbus = R"(
[device]
backend = "modbus-tcp"
[device.registers.volume]
address = 0
)";
const char* const kHidDevice = "[device]\nbackend = \"hid\"\npath = \"/dev/hidraw-absent\"\n";
const char* const kCamera = "[device]\nbackend = \"v4l2\"\ndevice = \"/dev/video-absent\"\n";

TEST_F(Backends, ThoseOfTheBuildAreMadeTheOthersNamedAtStartUp) {
  const std::string modbus = lack_of(kModbus);
  if (TIDAL_HAVE_MODBUS) {
    EXPECT_EQ(modbus, "");
  } else {
    EXPECT_EQ(modbus, path("station.toml") +
                          ": [device] backend = \"modbus-tcp\" needs libmodbus, which this build "
                          "of tidal-spirometry lacks (configured with TIDAL_MODBUS=OFF, or "
                          "libmodbus-dev was missing): rebuild with it, or try the configuration "
                          "with backend = \"sim\" or \"file\"");
  }
  const std::string hid = lack_of(kHidDevice);
  EXPECT_EQ(hid.empty(), bool(TIDAL_HAVE_HID)) << hid;
  if (!TIDAL_HAVE_HID) {
    EXPECT_NE(hid.find("needs hidapi for a real device, which this build"), std::string::npos);
    EXPECT_NE(hid.find("recording = \"FILE\""), std::string::npos) << hid;
  }
  const std::string camera = lack_of(kCamera);
  EXPECT_EQ(camera.empty(), bool(TIDAL_HAVE_V4L2)) << camera;
  if (!TIDAL_HAVE_V4L2) {
    EXPECT_NE(camera.find("needs libv4l2 for a real camera, which this build"), std::string::npos);
    EXPECT_NE(camera.find("synthetic = true"), std::string::npos) << camera;
  }
}

TEST_F(Backends, SimFileRecordingsAndTheSyntheticMarkerNeedNoLibrary) {
  std::ofstream(file("trace.csv")) << "time_s,volume_ml\n0,1\n0.02,2\n";
  std::ofstream(file("lab.hex")) << "0 01 2c 01\n";
  for (const std::string text :
       {"[device]\nbackend = \"sim\"\n", "[device]\nbackend = \"file\"\npath = \"trace.csv\"\n",
        "[device]\nbackend = \"hid\"\nrecording = \"lab.hex\"\n",
        "[device]\nbackend = \"v4l2\"\nsynthetic = true\n"})
    EXPECT_EQ(lack_of(text), "") << text;
}

}  // namespace
}  // namespace tidal::services::spirometry
