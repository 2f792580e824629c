// Numbers in HID reports: a value of one of these types at a byte offset, in either byte order.
//
//   const double raw = hid::decode_value(report.subspan(3), hid::ValueType::int16,
//                                        hid::ByteOrder::little);
//
// Two's complement for the signed types, IEEE 754 binary32 for float32. Nothing here
// allocates or throws: the 1 kHz haptic loop decodes with it. Any thread may call it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

namespace tidal::hid {

enum class ValueType { int8, uint8, int16, uint16, int32, uint32, float32 };
enum class ByteOrder { little, big };

// "int8" ... "float32" (the names of ValueType); nullopt for any other name.
std::optional<ValueType> value_type_from_name(std::string_view name);
std::string_view value_type_name(ValueType type);
std::size_t value_bytes(ValueType type);
// The value in the first value_bytes(type) bytes of `bytes` (which must hold that many).
double decode_value(std::span<const std::uint8_t> bytes, ValueType type, ByteOrder order);
// Writes `value` into the first value_bytes(type) bytes of `bytes`: rounded to the nearest
// integer and clamped to the type's range (NaN gives 0) for the integer types.
void encode_value(double value, std::span<std::uint8_t> bytes, ValueType type, ByteOrder order);

}  // namespace tidal::hid
