// tidal-spirometry's TOML (services/spirometry/config.cpp): a full file read back, and every
// kind of mistake named by file, line, column and key.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "services/spirometry/config.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::services::spirometry {
namespace {

class SpirometryConfig_ : public testing::ScratchFolder {
 protected:
  std::filesystem::path write(const std::string& text, const std::string& name = "station.toml") {
    std::ofstream(file(name)) << text;
    return file(name);
  }
  // The message of the ConfigError that loading `text` gives.
  std::string error_of(const std::string& text) {
    const std::filesystem::path path = write(text);
    try {
      load_config(path);
    } catch (const ConfigError& error) {
      return error.what();
    }
    ADD_FAILURE() << "no ConfigError for:\n" << text;
    return {};
  }
  std::string at(int line, int column) const {
    return path("station.toml") + ":" + std::to_string(line) + ":" + std::to_string(column) + ": ";
  }
};

TEST_F(SpirometryConfig_, ReadsEveryKeyOfAModbusRtuDevice) {
  const SpirometryConfig config = load_config(write(R"(
[device]
backend = "modbus-rtu"
port = "/dev/ttyACM0"
baud = 9600
parity = "E"
stop_bits = 2
slave = 7
poll_hz = 25
timeout_ms = 120
[device.registers.flow]
address = 16
function = 3
type = "float32"
word_order = "little"
scale = 0.5
offset = -2
[device.registers.status]
address = 18
function = 3
type = "uint16"
[signal]
derivative_window = 5
drift = "end-expiration"
drift_hysteresis_ml = 80
drift_breaths = 3
range_ml = [-200, 2500]
[reconnect]
initial_ms = 50
max_ms = 800
)"));
  EXPECT_EQ(config.backend, "modbus-rtu");
  const auto& m = std::get<ModbusSettings>(config.device);
  EXPECT_FALSE(m.tcp);
  EXPECT_EQ(m.port, "/dev/ttyACM0");
  EXPECT_EQ(m.baud, 9600);
  EXPECT_EQ(m.parity, 'E');
  EXPECT_EQ(m.stop_bits, 2);
  EXPECT_EQ(m.slave, 7);
  EXPECT_EQ(m.poll_hz, 25);
  EXPECT_EQ(m.timeout_ms, 120);
  EXPECT_EQ(m.quantity, Quantity::flow);
  EXPECT_EQ(m.value.address, 16);
  EXPECT_EQ(m.value.function, 3);
  EXPECT_EQ(m.value.type, RegisterType::float32);
  EXPECT_EQ(m.value.word_order, WordOrder::little);
  EXPECT_EQ(config.calibration.scale, 0.5);
  EXPECT_EQ(config.calibration.offset, -2);
  ASSERT_TRUE(m.status);
  EXPECT_EQ(m.status->address, 18);
  EXPECT_EQ(config.signal.derivative_window, 5u);
  EXPECT_TRUE(config.signal.drift_correction);
  EXPECT_EQ(config.signal.drift_hysteresis_ml, 80);
  EXPECT_EQ(config.signal.drift_breaths, 3u);
  EXPECT_EQ(config.signal.volume_min_ml, -200);
  EXPECT_EQ(config.signal.volume_max_ml, 2500);
  EXPECT_EQ(config.reconnect.initial_ms, 50);
  EXPECT_EQ(config.reconnect.max_ms, 800);
}

TEST_F(SpirometryConfig_, UnknownKeyNamesLineKeyAndTheKnownOnes) {
  const std::string message = error_of(R"([device]
backend = "modbus-tcp"
port = 502
[device.registers.volume]
adress = 3
)");
  EXPECT_EQ(message, at(5, 1) +
                         "[device.registers.volume] key \"adress\" is unknown (known: address, "
                         "function, type, word_order, scale, offset)");
}

TEST_F(SpirometryConfig_, WrongTypeNamesTheKeyAndWhatItIs) {
  const std::string message = error_of(R"([device]
backend = "modbus-rtu"
port = "/dev/ttyUSB0"
baud = "fast"
[device.registers.volume]
address = 0
)");
  EXPECT_EQ(message, at(4, 8) + "[device] key \"baud\" must be an integer, not a string");
}

TEST_F(SpirometryConfig_, MissingRequiredKeyNamesTheTable) {
  const std::string message = error_of(R"([device]
backend = "modbus-rtu"
[device.registers.volume]
address = 0
)");
  EXPECT_NE(message.find(path("station.toml") + ":"), std::string::npos) << message;
  EXPECT_NE(message.find("[device] key \"port\" is missing: add e.g. port = \"/dev/ttyUSB0\""),
            std::string::npos)
      << message;
}

TEST_F(SpirometryConfig_, MissingDeviceTableOrBackendSaysWhatToWrite) {
  EXPECT_NE(error_of("[signal]\nderivative_window = 5\n").find("no [device] table"),
            std::string::npos);
  EXPECT_EQ(error_of("[device]\nbackend = \"serial\"\n"),
            at(2, 11) +
                "[device] key \"backend\" is \"serial\": give one of modbus-rtu, modbus-tcp, sim, "
                "file, hid, v4l2");
}

TEST_F(SpirometryConfig_, MissingTraceFileIsNamed) {
  const std::string message = error_of("[device]\nbackend = \"file\"\npath = \"gone.csv\"\n");
  EXPECT_NE(message.find(at(3, 8) + "[device] key \"path\" names " + path("gone.csv") +
                         ", which is not a file"),
            std::string::npos)
      << message;
}

// An empty host would be dialled forever; an empty port or camera device opened in vain.
TEST_F(SpirometryConfig_, EmptyHostPortOrDeviceIsRefusedNamingTheKey) {
  EXPECT_EQ(error_of("[device]\nbackend = \"modbus-tcp\"\nhost = \"\"\n"
                     "[device.registers.volume]\naddress = 0\n"),
            at(3, 8) + "[device] key \"host\" is empty: give e.g. host = \"127.0.0.1\"");
  EXPECT_EQ(error_of("[device]\nbackend = \"modbus-rtu\"\nport = \"\"\n"
                     "[device.registers.volume]\naddress = 0\n"),
            at(3, 8) + "[device] key \"port\" is empty: give e.g. port = \"/dev/ttyUSB0\"");
  EXPECT_EQ(error_of("[device]\nbackend = \"v4l2\"\ndevice = \"\"\n"),
            at(3, 10) + "[device] key \"device\" is empty: give e.g. device = \"/dev/video0\"");
}

// A configuration named by a bare file name: its folder is the working folder, said as ".".
TEST_F(SpirometryConfig_, ARelativeConfigPathNamesItsFolder) {
  write("[device]\nbackend = \"file\"\npath = \"gone.csv\"\n");
  const std::filesystem::path before = std::filesystem::current_path();
  std::filesystem::current_path(folder_);
  std::string message;
  try {
    load_config("station.toml");
  } catch (const ConfigError& error) {
    message = error.what();
  }
  std::filesystem::current_path(before);
  EXPECT_NE(message.find("(relative to .)"), std::string::npos) << message;
  EXPECT_EQ(message.find("(relative to )"), std::string::npos) << message;
}

TEST_F(SpirometryConfig_, OverlappingRegistersAreCaught) {
  const std::string message = error_of(R"([device]
backend = "modbus-tcp"
[device.registers.volume]
address = 10
type = "int32"
[device.registers.status]
address = 11
)");
  EXPECT_EQ(message, at(6, 1) +
                         "[device.registers] key \"status\" registers 11…11 overlap volume's "
                         "10…11 (function 4): give each value its own registers");
}

TEST_F(SpirometryConfig_, OutOfRangeValuesAndBadChoicesNameTheKey) {
  EXPECT_EQ(error_of("[device]\nbackend = \"sim\"\nrate_hz = 0\n"),
            at(3, 11) + "[device] key \"rate_hz\" is 0: give 1 … 1000");
  EXPECT_EQ(error_of("[device]\nbackend = \"sim\"\n[signal]\ndrift = \"yes\"\n"),
            at(4, 9) + "[signal] key \"drift\" is \"yes\": give one of off, end-expiration");
  EXPECT_EQ(error_of("[device]\nbackend = \"sim\"\n[signal]\nrange_ml = [3000, -500]\n"),
            at(4, 12) + "[signal] key \"range_ml\" is [3000, -500]: min must be below max");
}

TEST_F(SpirometryConfig_, SyntaxErrorsCarryTheirPosition) {
  const std::string message = error_of("[device]\nbackend = \"sim\nrate_hz = 5\n");
  EXPECT_TRUE(message.starts_with(path("station.toml") + ":2:")) << message;
}

TEST_F(SpirometryConfig_, AbsentFileSaysSo) {
  try {
    load_config(file("absent.toml"));
    ADD_FAILURE() << "no ConfigError";
  } catch (const ConfigError& error) {
    EXPECT_EQ(std::string(error.what()),
              path("absent.toml") +
                  ": no such file: give the station's spirometry TOML (docs/spirometry.md)");
  }
}

TEST_F(SpirometryConfig_, ReadsHidAndV4l2DevicesWithTheirCalibration) {
  const SpirometryConfig hid = load_config(write(R"([device]
backend = "hid"
vendor_id = 0x16c0
product_id = 0x0486
report_id = 2
byte_offset = 3
type = "uint16"
byte_order = "big"
quantity = "flow"
rate_hz = 100
scale = 0.25
offset = -10
)"));
  const auto& h = std::get<HidSettings>(hid.device);
  EXPECT_EQ(h.vendor_id, 0x16c0);
  EXPECT_EQ(h.product_id, 0x0486);
  EXPECT_EQ(h.report_id, 2);
  EXPECT_EQ(h.byte_offset, 3u);
  EXPECT_EQ(h.type, hid::ValueType::uint16);
  EXPECT_EQ(h.byte_order, hid::ByteOrder::big);
  EXPECT_EQ(h.quantity, Quantity::flow);
  EXPECT_EQ(h.rate_hz, 100);
  EXPECT_EQ(hid.calibration.scale, 0.25);
  EXPECT_EQ(hid.calibration.offset, -10);

  const SpirometryConfig camera = load_config(write(R"([device]
backend = "v4l2"
device = "/dev/video2"
width = 320
height = 240
pixel_format = "mjpeg"
fps = 25
roi = [40, 20, 200, 180]
threshold = 180
axis = "horizontal"
scale = -4
offset = 900
)"));
  const auto& c = std::get<CameraSettings>(camera.device);
  EXPECT_EQ(c.device, "/dev/video2");
  EXPECT_EQ(c.width, 320);
  EXPECT_EQ(c.pixel_format, PixelFormat::mjpeg);
  EXPECT_EQ(c.fps, 25);
  EXPECT_EQ(c.roi.x, 40);
  EXPECT_EQ(c.roi.height, 180);
  EXPECT_EQ(c.threshold, 180);
  EXPECT_EQ(c.axis, MarkerAxis::horizontal);
  EXPECT_EQ(camera.calibration.scale, -4);
}

TEST_F(SpirometryConfig_, HidWithoutADeviceAndBadRoiAreNamed) {
  EXPECT_NE(error_of("[device]\nbackend = \"hid\"\nreport_id = 1\n")
                .find(at(1, 1) + "[device] names no device: give path"),
            std::string::npos);
  EXPECT_EQ(error_of("[device]\nbackend = \"v4l2\"\nroi = [1, 2, 3]\n"),
            at(3, 7) +
                "[device] key \"roi\" must be 4 integers 0 … 16384, e.g. [x, y, width, height] = "
                "[200, 100, 240, 200]");
}

}  // namespace
}  // namespace tidal::services::spirometry
