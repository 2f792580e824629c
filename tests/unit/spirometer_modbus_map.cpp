// The Modbus register map and codec (libs/spirometer/modbus_map.cpp) that the service and
// tidal-device-emulator share: word layouts as they are on the wire, round trips, and the map
// the emulator reads from a station's file.
#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <string>

#include "spirometer/modbus_map.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::spirometer {
namespace {

RegisterSpec spec(RegisterType type, WordOrder order = WordOrder::big) {
  RegisterSpec reg;
  reg.type = type;
  reg.word_order = order;
  return reg;
}

TEST(ModbusRegisters, LaysOut32BitValuesInEitherWordOrder) {
  std::uint16_t words[2] = {};
  encode_register(spec(RegisterType::uint32), 0x12345678, words);
  EXPECT_EQ(words[0], 0x1234);
  EXPECT_EQ(words[1], 0x5678);
  encode_register(spec(RegisterType::uint32, WordOrder::little), 0x12345678, words);
  EXPECT_EQ(words[0], 0x5678);
  EXPECT_EQ(words[1], 0x1234);
  encode_register(spec(RegisterType::float32), 1.5, words);  // IEEE 754: 0x3fc00000
  EXPECT_EQ(words[0], 0x3fc0);
  EXPECT_EQ(words[1], 0x0000);
  const std::uint16_t wire[2] = {0xffff, 0xfffe};  // -2 as int32, big word order
  EXPECT_EQ(decode_register(spec(RegisterType::int32), wire), -2);
  EXPECT_EQ(decode_register(spec(RegisterType::int16), wire), -1);
  EXPECT_EQ(decode_register(spec(RegisterType::uint16), wire), 65535);
}

TEST(ModbusRegisters, RoundsAndClampsToIntegerTypes) {
  std::uint16_t words[2] = {};
  encode_register(spec(RegisterType::int16), -1234.6, words);
  EXPECT_EQ(decode_register(spec(RegisterType::int16), words), -1235);
  encode_register(spec(RegisterType::int16), 1e6, words);
  EXPECT_EQ(decode_register(spec(RegisterType::int16), words), 32767);
  encode_register(spec(RegisterType::uint16), -5, words);
  EXPECT_EQ(decode_register(spec(RegisterType::uint16), words), 0);
  for (const WordOrder order : {WordOrder::big, WordOrder::little}) {
    encode_register(spec(RegisterType::int32, order), -70000.4, words);
    EXPECT_EQ(decode_register(spec(RegisterType::int32, order), words), -70000);
    encode_register(spec(RegisterType::float32, order), 412.25, words);
    EXPECT_EQ(decode_register(spec(RegisterType::float32, order), words), 412.25);
  }
}

// What tidal-device-emulator --map reads: the [device] of a station's file, nothing else.
class StationFile : public testing::ScratchFolder {
 protected:
  std::filesystem::path write(const std::string& text) {
    std::ofstream(file("station.toml")) << text;
    return file("station.toml");
  }
  std::string error_of(const std::string& text) {
    try {
      read_modbus_device(write(text));
    } catch (const config::ConfigError& error) {
      return error.what();
    }
    ADD_FAILURE() << "no ConfigError for:\n" << text;
    return {};
  }
};

TEST_F(StationFile, ReadsTheModbusDeviceAndItsRegisters) {
  const ModbusSettings m = read_modbus_device(write(R"(
[device]
backend = "modbus-tcp"
port = 1502
unit = 7

[device.registers.flow]
address = 10
function = 3
type = "float32"
word_order = "little"
scale = 0.5

[device.registers.status]
address = 20

[signal]
derivative_window = 5
)"));
  EXPECT_TRUE(m.tcp);
  EXPECT_EQ(m.tcp_port, 1502);
  EXPECT_EQ(m.slave, 7);
  EXPECT_EQ(m.quantity, Quantity::flow);
  EXPECT_EQ(m.value.name, "flow");
  EXPECT_EQ(m.value.address, 10);
  EXPECT_EQ(m.value.function, 3);
  EXPECT_EQ(m.value.type, RegisterType::float32);
  EXPECT_EQ(m.value.word_order, WordOrder::little);
  EXPECT_EQ(m.value.calibration.scale, 0.5);
  ASSERT_TRUE(m.status.has_value());
  EXPECT_EQ(m.status->address, 20);
}

TEST_F(StationFile, AnotherBackendOrNoDeviceNamesFileLineAndKey) {
  EXPECT_EQ(error_of("[device]\nbackend = \"sim\"\n"),
            path("station.toml") +
                ":2:11: [device] key \"backend\" is \"sim\": a Modbus device has backend = "
                "\"modbus-rtu\" or \"modbus-tcp\"");
  EXPECT_NE(error_of("[signal]\n").find("key \"backend\" is missing"), std::string::npos);
  EXPECT_NE(error_of("[device]\nbackend = \"modbus-rtu\"\n")
                .find(":1:1: [device] key \"port\" is missing: add e.g. port = \"/dev/ttyUSB0\""),
            std::string::npos);
}

}  // namespace
}  // namespace tidal::spirometer
