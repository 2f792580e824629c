// The hid backend's hidapi transport (services/spirometry/devices/hidapi.cpp, built with
// TIDAL_HID) without a device: this machine has no /dev/hidraw*, so the real path is exercised
// up to its failing open.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "services/spirometry/devices/hid.hpp"

namespace tidal::services::spirometry {
namespace {

// Needs: no HID device 16c0:0486 attached (true on the build machines: no /dev/hidraw*).
TEST(HidDevice, WithoutTheDeviceOpenSaysWhatToCheck) {
  HidSettings settings;
  settings.vendor_id = 0x16c0;
  settings.product_id = 0x0486;
  settings.report_id = 1;
  settings.byte_offset = 1;
  auto device = make_hid_device(settings);
  try {
    device->open();
    GTEST_SKIP() << "a 16c0:0486 HID device is attached here";
  } catch (const DeviceError& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find("hid 16c0:0486: cannot open"), std::string::npos) << what;
    EXPECT_NE(what.find("--list-hid"), std::string::npos) << what;
    EXPECT_NE(what.find("udev"), std::string::npos) << what;
  }
}

TEST(HidDevice, WithoutThePathOpenNamesThePath) {
  HidSettings settings;
  settings.path = "/dev/hidraw-tidal-test-absent";
  auto device = make_hid_device(settings);
  try {
    device->open();
    FAIL() << "opened " << settings.path;
  } catch (const DeviceError& error) {
    EXPECT_NE(std::string(error.what()).find("hid /dev/hidraw-tidal-test-absent: cannot open"),
              std::string::npos)
        << error.what();
  }
}

// hidapi's hidraw backend lists one entry per /dev/hidraw* node: the same nodes the kernel
// shows (none on the build machines, where the listing must be empty, not made up).
TEST(HidDevice, ListsTheHidrawNodesTheKernelShows) {
  std::vector<std::string> nodes;
  for (const auto& entry : std::filesystem::directory_iterator("/dev"))
    if (entry.path().filename().string().starts_with("hidraw")) nodes.push_back(entry.path());
  const std::vector<HidDeviceInfo> listed = list_hid_devices();
  EXPECT_EQ(listed.size(), nodes.size());
  for (const HidDeviceInfo& info : listed)
    EXPECT_NE(std::find(nodes.begin(), nodes.end(), info.path), nodes.end()) << info.path;
}

}  // namespace
}  // namespace tidal::services::spirometry
