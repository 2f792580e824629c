// tidal-haptics' hid backend (services/haptics/devices/hid.cpp) on synthetic reports behind its
// operating-system seam: a SpaceMouse's translation report and a force device's map decoded,
// other report ids skipped, the force written as an output report, a short report and silence
// as faults, and no device through hidapi as a clear error (there is no /dev/hidraw here).
#include "services/haptics/devices/hid.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <deque>
#include <thread>
#include <vector>

namespace tidal::services::haptics {
namespace {

// Reports a test queues, and the ones the device wrote.
class QueuedReports final : public HidReports {
 public:
  std::deque<std::vector<std::uint8_t>> waiting;
  std::vector<std::vector<std::uint8_t>> written;
  bool fail_read = false;
  void open() override {}
  Result<std::size_t> read(std::span<std::uint8_t> report) override {
    if (fail_read) return Failed{"hid test: read failed"};
    if (waiting.empty()) return std::size_t(0);
    const std::vector<std::uint8_t> next = waiting.front();
    waiting.pop_front();
    const std::size_t count = std::min(next.size(), report.size());  // cut as hid_read cuts
    std::copy_n(next.begin(), count, report.begin());
    return count;
  }
  Status write(std::span<const std::uint8_t> report) override {
    written.emplace_back(report.begin(), report.end());
    return {};
  }
  void close() noexcept override {}
};

// A 3Dconnexion SpaceMouse's report 1: translation x, y, z as int16 little-endian at bytes 1, 3
// and 5 (report 2 is rotation, report 3 buttons); 0.1 mm per unit.
HidSettings spacemouse() {
  HidSettings s;
  s.vendor_id = 0x256f;
  s.product_id = 0xc635;
  s.report_id = 1;
  s.report_size_bytes = 13;
  for (std::size_t a = 0; a < 3; ++a)
    s.axes[a] = {1 + 2 * a, hid::ValueType::int16, hid::ByteOrder::little, 0.1};
  return s;
}

std::vector<std::uint8_t> translation(std::int16_t x, std::int16_t y, std::int16_t z) {
  const auto lo = [](std::int16_t v) { return std::uint8_t(std::uint16_t(v) & 0xff); };
  const auto hi = [](std::int16_t v) { return std::uint8_t(std::uint16_t(v) >> 8); };
  return {1, lo(x), hi(x), lo(y), hi(y), lo(z), hi(z)};
}

void expect_at(const glm::dvec3& got, const glm::dvec3& expected) {
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(got[a], expected[a], 1e-12) << "axis " << a;
}

TEST(HapticsHid, ASpaceMousesTranslationReportIsThePositionAndOtherReportsAreSkipped) {
  auto owned = std::make_unique<QueuedReports>();
  QueuedReports& reports = *owned;
  HidDevice device(spacemouse(), std::move(owned));
  device.open();
  EXPECT_EQ(device.describe(), "hid 256f:c635");
  EXPECT_FALSE(device.has_force());
  reports.waiting = {translation(100, -350, 7), {2, 1, 0, 2, 0, 3, 0}, {3, 1, 0}};
  const auto first = device.read();
  ASSERT_TRUE(first && *first);
  expect_at((*first)->position_mm, {10, -35, 0.7});
  EXPECT_EQ((*first)->seq, 1u);
  reports.waiting = {translation(1, 2, 3), translation(-4, 5, -6)};  // the newest wins
  const auto second = device.read();
  ASSERT_TRUE(second && *second);
  expect_at((*second)->position_mm, {-0.4, 0.5, -0.6});
  EXPECT_EQ((*second)->seq, 3u);
  const auto none = device.read();  // nothing waiting: no reading, no fault yet
  ASSERT_TRUE(none);
  EXPECT_FALSE(*none);
}

TEST(HapticsHid, AForceDeviceGetsItsForceAsAnOutputReportAndReportsItsButtons) {
  HidSettings s;
  s.path = "/dev/hidraw7";
  s.report_size_bytes = 13;  // unnumbered: the axes from byte 0
  s.axes = {HidField{0, hid::ValueType::int32, hid::ByteOrder::big, 1e-3},
            HidField{4, hid::ValueType::int32, hid::ByteOrder::big, 1e-3},
            HidField{8, hid::ValueType::int32, hid::ByteOrder::big, 1e-3}};
  s.buttons = HidField{12, hid::ValueType::uint8, hid::ByteOrder::little, 1};
  HidForceReport force;
  force.report_id = 5;
  force.report_size_bytes = 8;
  for (std::size_t a = 0; a < 3; ++a)
    force.axes[a] = {1 + 2 * a, hid::ValueType::int16, hid::ByteOrder::little, 1000};  // mN
  s.force = force;
  auto owned = std::make_unique<QueuedReports>();
  QueuedReports& reports = *owned;
  HidDevice device(s, std::move(owned));
  device.open();
  EXPECT_TRUE(device.has_force());
  reports.waiting = {{0, 0, 0x30, 0x39, 0xff, 0xff, 0xff, 0xff, 0, 0, 0, 0, 0b101}};
  const auto reading = device.read();
  ASSERT_TRUE(reading && *reading);
  expect_at((*reading)->position_mm, {12.345, -0.001, 0});
  EXPECT_EQ((*reading)->buttons, 0b101u);
  ASSERT_TRUE(device.command_force({1.5, -0.25, 40}, 1));
  ASSERT_EQ(reports.written.size(), 1u);
  // id 5; 1500 mN, -250 mN, and 40 N clamped to int16's 32767.
  EXPECT_EQ(reports.written[0],
            (std::vector<std::uint8_t>{5, 0xdc, 0x05, 0x06, 0xff, 0xff, 0x7f, 0}));
}

TEST(HapticsHid, AShortReportAFailedReadAndSilenceAreFaults) {
  HidSettings s = spacemouse();
  s.timeout_ms = 2;
  auto owned = std::make_unique<QueuedReports>();
  QueuedReports& reports = *owned;
  HidDevice device(s, std::move(owned));
  device.open();
  reports.waiting = {{1, 0, 0, 0}};
  const auto short_report = device.read();
  ASSERT_FALSE(short_report);
  EXPECT_NE(short_report.error().find("a report of 4 bytes is too short"), std::string::npos)
      << short_report.error();
  reports.fail_read = true;
  EXPECT_FALSE(device.read());
  reports.fail_read = false;
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const auto silent = device.read();
  ASSERT_FALSE(silent);
  EXPECT_NE(silent.error().find("no report for 2 ms"), std::string::npos) << silent.error();
}

TEST(HapticsHid, AMapThatDoesNotFitItsReportIsNamed) {
  HidSettings s = spacemouse();
  s.axes[2].byte_offset = 12;  // bytes 12..13 of 13
  EXPECT_NE(hid_settings_problem(s).find("axes.z: bytes 12..13 (int16) do not fit in "
                                         "report_size_bytes = 13"),
            std::string::npos)
      << hid_settings_problem(s);
  s = spacemouse();
  s.axes[0].byte_offset = 0;
  EXPECT_NE(hid_settings_problem(s).find("axes.x: byte_offset 0 is the report id byte"),
            std::string::npos);
  HidDevice device(s, std::make_unique<QueuedReports>());
  EXPECT_THROW(device.open(), DeviceError);
}

// No /dev/hidraw here: the real seam opens nothing until asked, then says what to check.
TEST(HapticsHid, NoDeviceThroughHidapiIsAClearError) {
  HidDevice device(spacemouse(), make_hidapi_reports(spacemouse()));
  EXPECT_EQ(device.describe(), "hid 256f:c635");
  try {
    device.open();
    GTEST_SKIP() << "a SpaceMouse is plugged in here";
  } catch (const DeviceError& error) {
    const std::string what = error.what();
    EXPECT_TRUE(what.starts_with("hid 256f:c635: ")) << what;
    EXPECT_TRUE(what.find("is it plugged in") != std::string::npos ||
                what.find("no hidapi") != std::string::npos)
        << what;
  }
}

}  // namespace
}  // namespace tidal::services::haptics
