// Messages of any type filled with deterministic values that reach the edges (extreme
// integers, random float bit patterns, empty and full strings and arrays), by walking the
// descriptor: for conformance tests that compare what other implementations decode.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "msg/descriptor.hpp"
#include "msg/types.hpp"

namespace tidal::testing {

using msg::Descriptor;
using msg::Field;
using msg::Primitive;
using msg::Shape;

// The trailing capacity a message (msg::Buffer) needs for fill_message().
inline constexpr std::size_t kFillTrailingCapacity = 7;

// splitmix64: small, seedable, the same on every machine.
class Random {
 public:
  explicit Random(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9;
    z = (z ^ (z >> 27)) * 0x94d049bb133111eb;
    return z ^ (z >> 31);
  }
  std::uint32_t below(std::uint32_t n) { return static_cast<std::uint32_t>(next() % n); }

 private:
  std::uint64_t state_;
};

// How many elements a bounded or trailing array (or string) gets: seed 1 fills it, seed 2
// leaves it empty, the others pick a count.
inline std::uint32_t element_count(std::uint32_t bound, int seed, Random& random) {
  if (seed == 1) return bound;
  if (seed == 2) return 0;
  return random.below(bound + 1);
}

inline void fill_primitive(Primitive primitive, std::byte* element, Random& random) {
  const std::uint64_t bits = random.next();
  switch (primitive) {
    case Primitive::Bool: {
      const bool value = (bits & 1) != 0;
      std::memcpy(element, &value, 1);
      return;
    }
    case Primitive::Float32: {
      float value;
      std::uint32_t word = static_cast<std::uint32_t>(bits);
      std::memcpy(&value, &word, sizeof value);
      if (!std::isfinite(value)) value = -0.0f;  // JSON cannot carry NaN or infinity
      std::memcpy(element, &value, sizeof value);
      return;
    }
    case Primitive::Float64: {
      double value;
      std::memcpy(&value, &bits, sizeof value);
      if (!std::isfinite(value)) value = 0.1;
      std::memcpy(element, &value, sizeof value);
      return;
    }
    default: {
      // Every integer: one time in four all ones or the sign bit alone (max / min / -1).
      std::uint64_t value = bits;
      const std::size_t size = primitive == Primitive::Int64 || primitive == Primitive::UInt64   ? 8
                               : primitive == Primitive::Int32 || primitive == Primitive::UInt32 ? 4
                               : primitive == Primitive::Int16 || primitive == Primitive::UInt16
                                   ? 2
                                   : 1;
      if ((bits >> 60) == 0) value = ~std::uint64_t{0};
      if ((bits >> 60) == 1) value = std::uint64_t{1} << (8 * size - 1);
      std::memcpy(element, &value, size);  // little-endian: the low bytes
      return;
    }
  }
}

inline void fill_message(const Descriptor& type, std::byte* message, int seed, Random& random);

inline void fill_string(std::byte* string, std::uint32_t capacity, int seed, Random& random) {
  const std::uint32_t size = element_count(capacity, seed, random);
  std::memcpy(string, &size, sizeof size);
  char* chars = reinterpret_cast<char*>(string + sizeof size);
  for (std::uint32_t i = 0; i < size; ++i) chars[i] = static_cast<char>(1 + random.below(127));
  chars[size] = '\0';
}

// Seed 1 fills every bounded and trailing array and string, seed 2 leaves them empty.
inline void fill_message(const Descriptor& type, std::byte* message, int seed, Random& random) {
  for (const Field& field : type.fields) {
    std::byte* member = message + field.offset;
    std::byte* first = member;
    std::uint32_t count = 1;
    if (field.shape == Shape::Fixed) count = field.count;
    if (field.shape == Shape::Bounded) {
      count = element_count(field.count, seed, random);
      first = member + field.elements_offset;
    }
    if (field.shape == Shape::Trailing) {
      count = element_count(kFillTrailingCapacity, seed, random);
      first = member + (msg::trailing_offset(type.size) - field.offset);
    }
    if (field.shape == Shape::Bounded || field.shape == Shape::Trailing)
      std::memcpy(member, &count, sizeof count);
    for (std::uint32_t i = 0; i < count; ++i) {
      std::byte* element = first + i * field.element_bytes;
      if (field.primitive == Primitive::String)
        fill_string(element, field.string_capacity, seed, random);
      else if (field.primitive == Primitive::Message)
        fill_message(*field.nested, element, seed, random);
      else
        fill_primitive(field.primitive, element, random);
    }
  }
}

}  // namespace tidal::testing
