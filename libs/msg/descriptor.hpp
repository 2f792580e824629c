// Run-time description of a message type, emitted by the generator for every messages/*.msg.
// Everything that handles messages without knowing their C++ type (CDR, JSON, the topic
// tools, MCAP, DDS) walks a Descriptor; one implementation of each serves every message.
#pragma once

#include <concepts>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

namespace tidal::msg {

enum class Primitive : std::uint8_t {
  Bool,
  Byte,
  Char,
  Int8,
  UInt8,
  Int16,
  UInt16,
  Int32,
  UInt32,
  Int64,
  UInt64,
  Float32,
  Float64,
  String,
  Message  // Message: a nested type, see Field::nested
};

enum class Shape : std::uint8_t {
  Single,    // T
  Fixed,     // T[N]        (std::array-like, no length on the wire)
  Bounded,   // T[<=N]      (BoundedVector)
  Trailing,  // T[]         (TrailingArray, last field only)
};

struct Descriptor;

struct Field {
  std::string_view name;
  Primitive primitive;
  Shape shape;
  std::uint32_t count;            // N for Fixed and Bounded; 0 otherwise
  std::uint32_t string_capacity;  // N of string<=N; 0 for non-strings
  std::uint32_t offset;           // byte offset of the member in the struct
  std::uint32_t element_bytes;    // sizeof one element in memory (a BoundedString, a nested struct)
  std::uint32_t elements_offset;  // Bounded: offset of data_ within the BoundedVector member
  const Descriptor* nested;       // for Primitive::Message
  std::string_view ros_type;      // as written in the schema, e.g. "float64[3]", "string<=32",
                                  // "tidal_msgs/Header", "tidal_msgs/ProcessEntry[<=16]"
};

struct Constant {
  std::string_view name;
  Primitive primitive;
  std::string_view value;  // as written in the .msg file
};

struct Descriptor {
  std::string_view name;         // short name, e.g. "SurrogateSample"
  std::string_view type_name;    // ROS 2 full name, e.g. "tidal_msgs/msg/SurrogateSample"
  std::string_view schema_text;  // canonical ros2msg text, dependencies appended (MCAP schema)
  std::uint64_t schema_hash;     // fnv1a_64(schema_text)
  std::uint32_t size;            // sizeof the struct
  std::uint32_t align;           // alignof the struct
  std::span<const Field> fields;
  std::span<const Constant> constants;
  const Field* trailing;  // the TrailingArray field, or nullptr
  // A default-constructed message (the .msg defaults), `size` bytes: copy it to make one.
  const void* default_message = nullptr;

  // Bytes of a message in memory with room for `trailing_capacity` trailing elements.
  std::size_t bytes_with(std::size_t trailing_capacity) const;
};

// The C++ message types the generator emits.
template <typename T>
concept Message = requires {
  { T::descriptor() } -> std::same_as<const Descriptor&>;
};

// 64-bit FNV-1a: the schema hash, so equal schemas give equal hashes in every process.
constexpr std::uint64_t fnv1a_64(std::string_view text) {
  std::uint64_t hash = 0xcbf29ce484222325;
  for (const char c : text) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 0x100000001b3;
  }
  return hash;
}

// All generated message types, sorted by name.
std::span<const Descriptor* const> all_descriptors();
// By short name ("MotionField") or full name ("tidal_msgs/msg/MotionField"); nullptr if none.
const Descriptor* find_descriptor(std::string_view name);

}  // namespace tidal::msg
