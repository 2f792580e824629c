// How code that walks descriptors reaches a field's elements in memory. Internal to libs/msg.
// Everything goes through memcpy: the walkers see bytes, not the C++ types.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "msg/descriptor.hpp"
#include "msg/types.hpp"

namespace tidal::msg::detail {

// BoundedString, BoundedVector and TrailingArray all start with their uint32 size_.
static_assert(offsetof(BoundedString<1>, size_) == 0);
using AnyBoundedVector = BoundedVector<double, 1>;
static_assert(offsetof(AnyBoundedVector, size_) == 0);
// A BoundedString's characters follow its size word whatever its capacity.
inline constexpr std::size_t kStringCharsOffset = offsetof(BoundedString<1>, data_);
static_assert(kStringCharsOffset == offsetof(BoundedString<1000>, data_));

inline std::uint32_t load_u32(const std::byte* at) {
  std::uint32_t value;
  std::memcpy(&value, at, sizeof value);
  return value;
}

inline void store_u32(std::byte* at, std::uint32_t value) {
  std::memcpy(at, &value, sizeof value);
}

// Bytes of one element of a primitive on the wire and in memory; 0 for strings and messages.
constexpr std::size_t primitive_bytes(Primitive primitive) {
  switch (primitive) {
    case Primitive::Bool:
    case Primitive::Byte:
    case Primitive::Char:
    case Primitive::Int8:
    case Primitive::UInt8:
      return 1;
    case Primitive::Int16:
    case Primitive::UInt16:
      return 2;
    case Primitive::Int32:
    case Primitive::UInt32:
    case Primitive::Float32:
      return 4;
    case Primitive::Int64:
    case Primitive::UInt64:
    case Primitive::Float64:
      return 8;
    case Primitive::String:
    case Primitive::Message:
      return 0;
  }
  return 0;
}

// The trailing elements of a TrailingArray member start where TrailingArray::data() says:
// the first 64-byte boundary after the member.
inline std::byte* trailing_elements(std::byte* member) {
  const auto end = reinterpret_cast<std::uintptr_t>(member) + sizeof(TrailingArray<std::byte>);
  const auto first = (end + kTrailingAlign - 1) / kTrailingAlign * kTrailingAlign;
  return member + (first - reinterpret_cast<std::uintptr_t>(member));
}

inline std::uint32_t trailing_capacity(const std::byte* member) {
  return load_u32(member + offsetof(TrailingArray<std::byte>, capacity_));
}

// Where a field's elements are and how many may be there.
struct Elements {
  std::byte* first;
  std::uint32_t bound;  // Single 1, Fixed N, Bounded N, Trailing the capacity_
};

inline Elements elements_of(const Field& field, std::byte* member) {
  switch (field.shape) {
    case Shape::Single:
      return {member, 1};
    case Shape::Fixed:
      return {member, field.count};
    case Shape::Bounded:
      return {member + field.elements_offset, field.count};
    case Shape::Trailing:
      return {trailing_elements(member), trailing_capacity(member)};
  }
  return {member, 0};
}

// Elements in use; a size word over the bound (a corrupt message) is cut to the bound so
// that no walker reads outside the message.
inline std::uint32_t used_count(const Field& field, const std::byte* member, std::uint32_t bound) {
  if (field.shape == Shape::Single || field.shape == Shape::Fixed) return bound;
  const std::uint32_t size = load_u32(member);
  return size < bound ? size : bound;
}

}  // namespace tidal::msg::detail
