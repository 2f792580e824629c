// The hid backend: report ids, short and non-finite reports, recorded files and their errors
// (the values' codec: hid_report_values.cpp; hidapi itself: spirometry_hidapi.cpp).
#include "services/spirometry/devices/hid.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <span>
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

TEST(HidSettings, DefaultsAreValid) {
  EXPECT_EQ(hid_settings_problem(HidSettings{}), std::nullopt);
}

TEST(HidSettings, ProblemsNameTheSetting) {
  HidSettings settings;
  settings.byte_offset = 62;
  settings.type = hid::ValueType::int32;
  auto problem = hid_settings_problem(settings);
  ASSERT_TRUE(problem);
  EXPECT_NE(problem->find("byte_offset = 62"), std::string::npos) << *problem;
  EXPECT_NE(problem->find("report_size = 64"), std::string::npos) << *problem;

  settings = {};
  settings.report_id = 3;
  settings.byte_offset = 0;
  problem = hid_settings_problem(settings);
  ASSERT_TRUE(problem);
  EXPECT_NE(problem->find("report id"), std::string::npos) << *problem;

  settings = {};
  settings.rate_hz = 0;
  problem = hid_settings_problem(settings);
  ASSERT_TRUE(problem);
  EXPECT_NE(problem->find("rate_hz"), std::string::npos) << *problem;
}

class HidRecording : public testing::ScratchFolder {
 protected:
  std::filesystem::path write(const std::string& name, const std::string& text) {
    std::ofstream(file(name)) << text;
    return file(name);
  }

  // A device that numbers its reports: report 1 carries an int16 volume at bytes 1..2,
  // report 2 (a battery level, say) must never be taken for it.
  HidSettings numbered(const std::filesystem::path& recording) {
    HidSettings settings;
    settings.vendor_id = 0x16c0;
    settings.product_id = 0x0486;
    settings.report_id = 1;
    settings.byte_offset = 1;
    settings.type = hid::ValueType::int16;
    settings.recording = recording;
    return settings;
  }
};

TEST_F(HidRecording, ReplaysValuesAndSkipsOtherReportIds) {
  auto device = make_hid_device(numbered(write("spirometer.hex",
                                               "# offset_ms  report\n"
                                               "0.0  01 2c 01 00\n"
                                               "0.0  02 63 00 00   # battery 99 %\n"
                                               "\n"
                                               "0.5  01f4010000\n"
                                               "1.0  01 18 fc 00\n")));
  device->open();
  std::vector<double> values;
  while (auto reading = read_ok(*device, 50ms)) {
    EXPECT_EQ(reading->quality, 0u);
    EXPECT_GT(reading->stamp_ns, 0u);
    values.push_back(reading->raw);
  }
  EXPECT_EQ(values, (std::vector<double>{300, 500, -1000}));
  device->close();

  // Opening again starts the recording again.
  device->open();
  auto first = read_ok(*device, 50ms);
  ASSERT_TRUE(first);
  EXPECT_EQ(first->raw, 300);
}

TEST_F(HidRecording, UnnumberedReportsStartWithData) {
  HidSettings settings;
  settings.report_id = 0;
  settings.byte_offset = 0;
  settings.type = hid::ValueType::float32;
  settings.byte_order = hid::ByteOrder::big;
  settings.quantity = Quantity::flow;
  settings.recording = write("flow.hex", "0 44001000\n0 c4001000\n");
  auto device = make_hid_device(settings);
  EXPECT_EQ(device->quantity(), Quantity::flow);
  device->open();
  EXPECT_EQ(read_ok(*device, 50ms)->raw, 512.25);
  EXPECT_EQ(read_ok(*device, 50ms)->raw, -512.25);
  EXPECT_EQ(read_ok(*device, 10ms), std::nullopt);
}

TEST_F(HidRecording, ReportsComeAtTheirRecordedTimeNotEarlier) {
  auto device = make_hid_device(numbered(write("slow.hex", "0 01 01 00\n600000 01 02 00\n")));
  device->open();
  EXPECT_EQ(read_ok(*device, 50ms)->raw, 1);
  EXPECT_EQ(read_ok(*device, 10ms), std::nullopt);  // the next one is ten minutes away
}

TEST_F(HidRecording, OnlyOtherReportIdsWithinTheTimeoutIsNothing) {
  auto device = make_hid_device(numbered(write("battery.hex", "0 02 63 00\n0 03 00 00\n")));
  device->open();
  EXPECT_EQ(read_ok(*device, 20ms), std::nullopt);
}

TEST_F(HidRecording, ShortReportIsAFailedReadGivingBothLengths) {
  auto device = make_hid_device(numbered(write("short.hex", "0 01 2c\n")));
  device->open();
  const auto read = device->read(50ms);  // a failure, not an exception
  ASSERT_FALSE(read) << "a short report was decoded";
  const std::string& what = read.error();
  EXPECT_NE(what.find("hid 16c0:0486 report 1"), std::string::npos) << what;
  EXPECT_NE(what.find("2 bytes"), std::string::npos) << what;
  EXPECT_NE(what.find("bytes 1..2"), std::string::npos) << what;
  EXPECT_NE(what.find("byte_offset"), std::string::npos) << what;
}

TEST_F(HidRecording, NonFiniteFloatIsFlaggedWithTheLastGoodValue) {
  HidSettings settings = numbered(write("nan.hex",
                                        "0 01 00 10 00 44\n"     // 512.25
                                        "0 01 00 00 c0 7f\n"     // NaN
                                        "0 01 00 00 80 7f\n"     // +inf
                                        "0 01 00 00 80 3f\n"));  // 1.0
  settings.type = hid::ValueType::float32;
  auto device = make_hid_device(settings);
  device->open();
  auto reading = read_ok(*device, 50ms);
  EXPECT_EQ(reading->raw, 512.25);
  EXPECT_EQ(reading->quality, 0u);
  for (int i = 0; i < 2; ++i) {
    reading = read_ok(*device, 50ms);
    EXPECT_EQ(reading->raw, 512.25);
    EXPECT_EQ(reading->quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
  }
  reading = read_ok(*device, 50ms);
  EXPECT_EQ(reading->raw, 1.0);
  EXPECT_EQ(reading->quality, 0u);
}

TEST_F(HidRecording, NonFiniteBeforeAnyGoodValueIsFlaggedZero) {
  HidSettings settings = numbered(write("nan.hex", "0 01 00 00 c0 7f\n"));
  settings.type = hid::ValueType::float32;
  auto device = make_hid_device(settings);
  device->open();
  auto reading = read_ok(*device, 50ms);
  EXPECT_EQ(reading->raw, 0);
  EXPECT_EQ(reading->quality, msg::SurrogateSample::QUALITY_OUT_OF_RANGE);
}

TEST_F(HidRecording, ReportLongerThanReportSizeIsCutLikeHidapi) {
  HidSettings settings = numbered(write("long.hex", "0 01 2c 01 00 00 00 00 00 ff\n"));
  settings.report_size_bytes = 3;
  auto device = make_hid_device(settings);
  device->open();
  EXPECT_EQ(read_ok(*device, 50ms)->raw, 300);
}

TEST_F(HidRecording, BadFilesNameFileAndLine) {
  const auto expect_error = [&](const std::string& text, const std::string& where,
                                const std::string& what) {
    auto path = write("bad.hex", text);
    auto device = make_hid_device(numbered(path));
    try {
      device->open();
      FAIL() << "accepted: " << text;
    } catch (const DeviceError& error) {
      const std::string message = error.what();
      EXPECT_NE(message.find(path.string() + ":" + where), std::string::npos) << message;
      EXPECT_NE(message.find(what), std::string::npos) << message;
    }
  };
  expect_error("0 01 2c 01\n5 01 2g 01\n", "2:", "`g` is not a hex digit");
  expect_error("0 01 2c 0\n", "1:", "two digits");
  expect_error("0 012 c01\n", "1:", "two digits");
  expect_error("# header\nabc 01 2c 01\n", "2:", "`abc` is not a time");
  expect_error("10 01 2c 01\n5 01 2c 01\n", "2:", "backwards");
  expect_error("0\n", "1:", "no report bytes");
  expect_error("-1 01\n", "1:", ">= 0");
}

TEST_F(HidRecording, MissingOrEmptyFileSaysSo) {
  auto device = make_hid_device(numbered(file("absent.hex")));
  try {
    device->open();
    FAIL();
  } catch (const DeviceError& error) {
    EXPECT_NE(std::string(error.what()).find("absent.hex: cannot open"), std::string::npos)
        << error.what();
  }
  device = make_hid_device(numbered(write("empty.hex", "# nothing recorded\n")));
  EXPECT_THROW(device->open(), DeviceError);
}

TEST_F(HidRecording, OpenChecksSettingsFirst) {
  HidSettings settings = numbered(write("fine.hex", "0 01 2c 01\n"));
  settings.byte_offset = 64;
  auto device = make_hid_device(settings);
  try {
    device->open();
    FAIL();
  } catch (const DeviceError& error) {
    EXPECT_NE(std::string(error.what()).find("byte_offset = 64"), std::string::npos)
        << error.what();
  }
}

// A lab replays a captured device by naming the recording in the station's file, relative to
// that file; the service calibrates raw * scale + offset.
TEST_F(HidRecording, ReplaysFromTheConfigFile) {
  write("captured.hex", "0 01 2c 01\n0 02 00 00\n1 01 f4 01\n");
  std::ofstream(file("station.toml")) << R"([device]
backend = "hid"
vendor_id = 0x16c0
product_id = 0x0486
recording = "captured.hex"
report_id = 1
byte_offset = 1
type = "int16"
scale = 2.0
offset = -100
)";
  const SpirometryConfig config = load_config(file("station.toml"));
  auto device = make_device(config);
  EXPECT_EQ(device->describe(),
            "hid 16c0:0486 report 1 (recording " + (folder_ / "captured.hex").string() + ")");
  device->open();
  EXPECT_EQ(config.calibration.apply(read_ok(*device, 50ms)->raw), 500);
  EXPECT_EQ(config.calibration.apply(read_ok(*device, 50ms)->raw), 900);
}

TEST(HidDevice, DescribesItselfForMessages) {
  HidSettings settings;
  settings.vendor_id = 0x16c0;
  settings.product_id = 0x0486;
  settings.report_id = 1;
  auto device = make_hid_device(settings);
  EXPECT_EQ(device->describe(), "hid 16c0:0486 report 1");
  EXPECT_EQ(device->source(), "hid");
  EXPECT_EQ(device->rate_hz(), 50);
  settings.path = "/dev/hidraw7";
  settings.report_id = 0;
  settings.recording = "lab.hex";
  EXPECT_EQ(make_hid_device(settings)->describe(), "hid /dev/hidraw7 (recording lab.hex)");
  settings.path.clear();
  settings.vendor_id = settings.product_id = 0;
  settings.report_id = 2;
  EXPECT_EQ(make_hid_device(settings)->describe(), "hid report 2 (recording lab.hex)");
}

// A transport that hands over recorded reports as hidapi would, and records how it is used.
class RecordedReports final : public HidTransport {
 public:
  struct Log {
    int opened = 0, closed = 0;
    std::vector<std::size_t> buffer_sizes;
  };
  RecordedReports(std::vector<std::vector<std::uint8_t>> reports, Log& log)
      : reports_(std::move(reports)), log_(log) {}
  void open() override {
    ++log_.opened;
    next_ = 0;
  }
  Result<std::size_t> read_report(std::span<std::uint8_t> report,
                                  std::chrono::milliseconds) override {
    log_.buffer_sizes.push_back(report.size());
    if (next_ == reports_.size()) return 0;
    const std::vector<std::uint8_t>& bytes = reports_[next_++];
    const std::size_t count = std::min(bytes.size(), report.size());  // hidapi cuts, too
    std::copy_n(bytes.begin(), count, report.begin());
    return count;
  }
  void close() noexcept override { ++log_.closed; }

 private:
  std::vector<std::vector<std::uint8_t>> reports_;
  std::size_t next_ = 0;
  Log& log_;
};

TEST(HidDevice, DecodesEachReportItsTransportHandsOver) {
  HidSettings settings;
  settings.report_id = 4;
  settings.byte_offset = 2;
  settings.type = hid::ValueType::int16;
  settings.byte_order = hid::ByteOrder::big;
  settings.report_size_bytes = 8;
  RecordedReports::Log log;
  HidDevice device(settings, std::make_unique<RecordedReports>(
                                 std::vector<std::vector<std::uint8_t>>{
                                     {0x04, 0xaa, 0x01, 0x2c},              // 300
                                     {0x05, 0x00, 0x7f, 0xff},              // another report id
                                     {0x04, 0x00, 0xfc, 0x18, 0x00, 0x00},  // -1000
                                     {0x04, 0x00, 0x7f, 0xff, 1, 2, 3, 4, 5, 6}},  // 32767, cut
                                 log));
  device.open();
  std::vector<double> values;
  while (auto reading = read_ok(device, 50ms)) {
    EXPECT_EQ(reading->quality, 0u);
    values.push_back(reading->raw);
  }
  EXPECT_EQ(values, (std::vector<double>{300, -1000, 32767}));
  EXPECT_EQ(log.opened, 1);
  // Every read asks for report_size_bytes: the largest report the device sends.
  EXPECT_EQ(log.buffer_sizes, std::vector<std::size_t>(5, 8));
  device.close();
  EXPECT_EQ(log.closed, 1);
}

}  // namespace
}  // namespace tidal::services::spirometry
