// The Modbus register codec (services/spirometry/devices/modbus.cpp) that the service and
// tidal-device-emulator share: word layouts as they are on the wire, and round trips.
#include <gtest/gtest.h>

#include <cstdint>

#include "services/spirometry/devices/modbus.hpp"

namespace tidal::services::spirometry {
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

}  // namespace
}  // namespace tidal::services::spirometry
