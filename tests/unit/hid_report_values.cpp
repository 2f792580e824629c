// The numbers of HID reports (libs/hid/report_values.hpp): every type in both byte orders, read
// and written, with the integers' rounding and clamping.
#include "hid/report_values.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace tidal::hid {
namespace {

double decode(std::vector<std::uint8_t> bytes, ValueType type, ByteOrder order) {
  return decode_value(bytes, type, order);
}

TEST(HidReportValues, DecodesEveryTypeInBothByteOrders) {
  using enum ValueType;
  EXPECT_EQ(decode({0x85}, int8, ByteOrder::little), -123);
  EXPECT_EQ(decode({0x85}, uint8, ByteOrder::big), 133);
  EXPECT_EQ(decode({0x2c, 0x01}, int16, ByteOrder::little), 300);
  EXPECT_EQ(decode({0x01, 0x2c}, int16, ByteOrder::big), 300);
  EXPECT_EQ(decode({0x18, 0xfc}, int16, ByteOrder::little), -1000);
  EXPECT_EQ(decode({0xfc, 0x18}, int16, ByteOrder::big), -1000);
  EXPECT_EQ(decode({0x18, 0xfc}, uint16, ByteOrder::little), 64536);
  EXPECT_EQ(decode({0xfc, 0x18}, uint16, ByteOrder::big), 64536);
  EXPECT_EQ(decode({0x40, 0xe2, 0x01, 0x00}, int32, ByteOrder::little), 123456);
  EXPECT_EQ(decode({0x00, 0x01, 0xe2, 0x40}, int32, ByteOrder::big), 123456);
  EXPECT_EQ(decode({0xc0, 0x1d, 0xfe, 0xff}, int32, ByteOrder::little), -123456);
  EXPECT_EQ(decode({0xff, 0xfe, 0x1d, 0xc0}, int32, ByteOrder::big), -123456);
  EXPECT_EQ(decode({0xc0, 0x1d, 0xfe, 0xff}, uint32, ByteOrder::little), 4294843840.0);
  EXPECT_EQ(decode({0xff, 0xff, 0xff, 0xff}, uint32, ByteOrder::big), 4294967295.0);
  // 512.25f is 0x44001000.
  EXPECT_EQ(decode({0x00, 0x10, 0x00, 0x44}, float32, ByteOrder::little), 512.25);
  EXPECT_EQ(decode({0x44, 0x00, 0x10, 0x00}, float32, ByteOrder::big), 512.25);
  EXPECT_EQ(decode({0x00, 0x10, 0x00, 0xc4}, float32, ByteOrder::little), -512.25);
}

TEST(HidReportValues, DecodesOnlyTheValuesBytes) {
  EXPECT_EQ(decode({0x2c, 0x01, 0xff, 0xff}, ValueType::int16, ByteOrder::little), 300);
}

TEST(HidReportValues, TypeNamesAreTheEnumsNames) {
  EXPECT_EQ(value_type_from_name("int8"), ValueType::int8);
  EXPECT_EQ(value_type_from_name("uint16"), ValueType::uint16);
  EXPECT_EQ(value_type_from_name("float32"), ValueType::float32);
  EXPECT_EQ(value_type_from_name("float"), std::nullopt);
  EXPECT_EQ(value_type_from_name("Int16"), std::nullopt);
  EXPECT_EQ(value_bytes(ValueType::uint8), 1u);
  EXPECT_EQ(value_bytes(ValueType::int16), 2u);
  EXPECT_EQ(value_bytes(ValueType::float32), 4u);
}

TEST(HidReportValues, EncodesWhatItDecodesRoundedAndClamped) {
  using enum ValueType;
  const auto encoded = [](double value, ValueType type, ByteOrder order) {
    std::vector<std::uint8_t> bytes(value_bytes(type) + 1, 0xee);  // the byte after stays
    encode_value(value, bytes, type, order);
    EXPECT_EQ(bytes.back(), 0xee);
    bytes.pop_back();
    return bytes;
  };
  EXPECT_EQ(encoded(300, int16, ByteOrder::little), (std::vector<std::uint8_t>{0x2c, 0x01}));
  EXPECT_EQ(encoded(-1000, int16, ByteOrder::big), (std::vector<std::uint8_t>{0xfc, 0x18}));
  EXPECT_EQ(encoded(-123456, int32, ByteOrder::little),
            (std::vector<std::uint8_t>{0xc0, 0x1d, 0xfe, 0xff}));
  EXPECT_EQ(encoded(512.25, float32, ByteOrder::little),
            (std::vector<std::uint8_t>{0x00, 0x10, 0x00, 0x44}));
  EXPECT_EQ(encoded(2.5, int8, ByteOrder::little), (std::vector<std::uint8_t>{0x03}));  // half away
  EXPECT_EQ(encoded(40000, int16, ByteOrder::little), (std::vector<std::uint8_t>{0xff, 0x7f}));
  EXPECT_EQ(encoded(-40000, int16, ByteOrder::little), (std::vector<std::uint8_t>{0x00, 0x80}));
  EXPECT_EQ(encoded(-5, uint8, ByteOrder::little), (std::vector<std::uint8_t>{0x00}));
  EXPECT_EQ(encoded(std::nan(""), uint16, ByteOrder::little), (std::vector<std::uint8_t>{0, 0}));
  EXPECT_EQ(encoded(std::numeric_limits<double>::infinity(), uint16, ByteOrder::big),
            (std::vector<std::uint8_t>{0xff, 0xff}));
  for (const ValueType type : {int8, uint8, int16, uint16, int32, uint32, float32})
    for (const ByteOrder order : {ByteOrder::little, ByteOrder::big}) {
      std::vector<std::uint8_t> bytes(value_bytes(type));
      encode_value(100, bytes, type, order);
      EXPECT_EQ(decode_value(bytes, type, order), 100) << value_type_name(type);
    }
}

}  // namespace
}  // namespace tidal::hid
