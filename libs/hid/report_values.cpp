#include "hid/report_values.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <iterator>
#include <limits>

namespace tidal::hid {

namespace {

constexpr std::string_view kTypeNames[] = {"int8",  "uint8",  "int16",  "uint16",
                                           "int32", "uint32", "float32"};

template <typename T>
std::uint32_t clamped_bits(double value) {
  if (!std::isfinite(value)) value = std::isnan(value) ? 0 : value;
  const double low = double(std::numeric_limits<T>::min());
  const double high = double(std::numeric_limits<T>::max());
  return std::uint32_t(T(std::clamp(std::round(value), low, high)));
}

}  // namespace

std::optional<ValueType> value_type_from_name(std::string_view name) {
  for (std::size_t i = 0; i < std::size(kTypeNames); ++i)
    if (kTypeNames[i] == name) return static_cast<ValueType>(i);
  return std::nullopt;
}

std::string_view value_type_name(ValueType type) {
  return kTypeNames[static_cast<std::size_t>(type)];
}

std::size_t value_bytes(ValueType type) {
  switch (type) {
    case ValueType::int8:
    case ValueType::uint8:
      return 1;
    case ValueType::int16:
    case ValueType::uint16:
      return 2;
    case ValueType::int32:
    case ValueType::uint32:
    case ValueType::float32:
      return 4;
  }
  return 0;
}

double decode_value(std::span<const std::uint8_t> bytes, ValueType type, ByteOrder order) {
  const std::size_t count = value_bytes(type);
  std::uint32_t bits = 0;
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t shift = order == ByteOrder::little ? i : count - 1 - i;
    bits |= static_cast<std::uint32_t>(bytes[i]) << (8 * shift);
  }
  switch (type) {
    case ValueType::int8:
      return static_cast<std::int8_t>(bits);
    case ValueType::uint8:
      return static_cast<std::uint8_t>(bits);
    case ValueType::int16:
      return static_cast<std::int16_t>(bits);
    case ValueType::uint16:
      return static_cast<std::uint16_t>(bits);
    case ValueType::int32:
      return static_cast<std::int32_t>(bits);
    case ValueType::uint32:
      return bits;
    case ValueType::float32:
      return std::bit_cast<float>(bits);
  }
  return 0;
}

void encode_value(double value, std::span<std::uint8_t> bytes, ValueType type, ByteOrder order) {
  std::uint32_t bits = 0;
  switch (type) {
    case ValueType::int8:
      bits = clamped_bits<std::int8_t>(value) & 0xffu;
      break;
    case ValueType::uint8:
      bits = clamped_bits<std::uint8_t>(value);
      break;
    case ValueType::int16:
      bits = clamped_bits<std::int16_t>(value) & 0xffffu;
      break;
    case ValueType::uint16:
      bits = clamped_bits<std::uint16_t>(value);
      break;
    case ValueType::int32:
      bits = clamped_bits<std::int32_t>(value);
      break;
    case ValueType::uint32:
      bits = clamped_bits<std::uint32_t>(value);
      break;
    case ValueType::float32:
      bits = std::bit_cast<std::uint32_t>(std::isnan(value) ? 0.0f : float(value));
      break;
  }
  const std::size_t count = value_bytes(type);
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t shift = order == ByteOrder::little ? i : count - 1 - i;
    bytes[i] = std::uint8_t(bits >> (8 * shift));
  }
}

}  // namespace tidal::hid
