#include "msg/cdr.hpp"

#include <fmt/format.h>

#include <cstring>

#include "msg/field_memory.hpp"

namespace tidal::msg {
namespace {

using detail::Elements;
using detail::load_u32;
using detail::primitive_bytes;
using detail::store_u32;

constexpr std::size_t kHeaderBytes = 4;
constexpr std::byte kLittleEndianHeader[kHeaderBytes] = {std::byte{0x00}, std::byte{0x01},
                                                         std::byte{0x00}, std::byte{0x00}};

// Alignment counts from the first byte after the encapsulation header.
std::size_t padding(std::size_t position, std::size_t alignment) {
  const std::size_t misalignment = (position - kHeaderBytes) % alignment;
  return misalignment == 0 ? 0 : alignment - misalignment;
}

// Writes to `out`, or only counts when `out` is null, so sizing and encoding share one walk.
class Writer {
 public:
  explicit Writer(std::byte* out) : out_(out) {}

  std::size_t position() const { return position_; }

  void align(std::size_t alignment) {
    const std::size_t pad = padding(position_, alignment);
    if (out_ != nullptr) std::memset(out_ + position_, 0, pad);
    position_ += pad;
  }
  void put(const void* bytes, std::size_t count) {
    if (out_ != nullptr) std::memcpy(out_ + position_, bytes, count);
    position_ += count;
  }
  void put_u32(std::uint32_t value) {
    align(4);
    put(&value, sizeof value);
  }

 private:
  std::byte* out_;
  std::size_t position_ = 0;
};

void encode_message(Writer& out, const Descriptor& type, const std::byte* message);

void encode_string(Writer& out, const std::byte* string, std::uint32_t capacity) {
  std::uint32_t size = load_u32(string);
  if (size > capacity) size = capacity;
  out.put_u32(size + 1);
  out.put(string + detail::kStringCharsOffset, size);
  const std::byte nul{0};
  out.put(&nul, 1);
}

void encode_field(Writer& out, const Field& field, const std::byte* member) {
  // The walk only reads; elements_of takes a mutable pointer because decoding shares it.
  auto* mutable_member = const_cast<std::byte*>(member);
  const Elements elements = detail::elements_of(field, mutable_member);
  const std::uint32_t count = detail::used_count(field, member, elements.bound);
  if (field.shape == Shape::Bounded || field.shape == Shape::Trailing) out.put_u32(count);

  if (field.primitive == Primitive::String) {
    for (std::uint32_t i = 0; i < count; ++i)
      encode_string(out, elements.first + i * field.element_bytes, field.string_capacity);
  } else if (field.primitive == Primitive::Message) {
    for (std::uint32_t i = 0; i < count; ++i)
      encode_message(out, *field.nested, elements.first + i * field.element_bytes);
  } else if (count > 0) {
    // Memory and wire agree (little-endian host, packed elements): one copy for the lot.
    const std::size_t size = primitive_bytes(field.primitive);
    out.align(size);
    out.put(elements.first, count * size);
  }
}

void encode_message(Writer& out, const Descriptor& type, const std::byte* message) {
  for (const Field& field : type.fields) encode_field(out, field, message + field.offset);
}

std::size_t encode(const Descriptor& type, const void* message, std::byte* out) {
  Writer writer(out);
  writer.put(kLittleEndianHeader, kHeaderBytes);
  encode_message(writer, type, static_cast<const std::byte*>(message));
  return writer.position();
}

class Reader {
 public:
  explicit Reader(std::span<const std::byte> bytes) : bytes_(bytes) {}

  std::size_t position() const { return position_; }
  std::size_t left() const { return bytes_.size() - position_; }

  bool align(std::size_t alignment, std::string& error) {
    return skip(padding(position_, alignment), error);
  }
  bool take(void* to, std::size_t count, std::string& error) {
    if (!available(count, error)) return false;
    std::memcpy(to, bytes_.data() + position_, count);
    position_ += count;
    return true;
  }
  bool take_u32(std::uint32_t& value, std::string& error) {
    return align(4, error) && take(&value, sizeof value, error);
  }
  const std::byte* peek() const { return bytes_.data() + position_; }
  bool skip(std::size_t count, std::string& error) {
    if (!available(count, error)) return false;
    position_ += count;
    return true;
  }

 private:
  bool available(std::size_t count, std::string& error) const {
    if (count <= left()) return true;
    error =
        fmt::format("truncated: needs {} bytes at offset {}, {} left", count, position_, left());
    return false;
  }

  std::span<const std::byte> bytes_;
  std::size_t position_ = 0;
};

bool decode_message(Reader& in, const Descriptor& type, std::byte* message, std::string& error);

bool decode_string(Reader& in, std::byte* string, std::uint32_t capacity, std::string& error) {
  std::uint32_t length = 0;
  if (!in.take_u32(length, error)) return false;
  if (length == 0) {
    error = "string length 0: CDR counts the terminating NUL, so at least 1";
    return false;
  }
  const std::uint32_t size = length - 1;
  if (size > capacity) {
    error = fmt::format("string of {} bytes exceeds string<={}", size, capacity);
    return false;
  }
  const std::byte* chars = in.peek();
  if (!in.skip(length, error)) return false;
  if (chars[size] != std::byte{0}) {
    error = "string is not NUL-terminated";
    return false;
  }
  store_u32(string, size);
  std::memcpy(string + detail::kStringCharsOffset, chars, length);  // the NUL included
  return true;
}

std::string element_name(const Field& field, std::uint32_t index) {
  if (field.shape == Shape::Single) return std::string(field.name);
  return fmt::format("{}[{}]", field.name, index);
}

bool decode_field(Reader& in, const Field& field, std::byte* member, std::string& error) {
  const Elements elements = detail::elements_of(field, member);
  std::uint32_t count = elements.bound;
  if (field.shape == Shape::Bounded || field.shape == Shape::Trailing) {
    if (!in.take_u32(count, error)) {
      error = fmt::format("{}: {}", field.name, error);
      return false;
    }
    if (count > elements.bound) {
      error = field.shape == Shape::Bounded
                  ? fmt::format("{}: {} elements exceed the bound of {}", field.name, count,
                                elements.bound)
                  : fmt::format("{}: {} elements exceed the trailing capacity of {}", field.name,
                                count, elements.bound);
      return false;
    }
    store_u32(member, count);
  }

  if (field.primitive == Primitive::String || field.primitive == Primitive::Message) {
    for (std::uint32_t i = 0; i < count; ++i) {
      std::byte* element = elements.first + i * field.element_bytes;
      if (field.primitive == Primitive::String) {
        if (decode_string(in, element, field.string_capacity, error)) continue;
        error = fmt::format("{}: {}", element_name(field, i), error);
      } else {
        if (decode_message(in, *field.nested, element, error)) continue;
        error = fmt::format("{}.{}", element_name(field, i), error);
      }
      return false;
    }
    return true;
  }
  if (count == 0) return true;
  const std::size_t size = primitive_bytes(field.primitive);
  if (!in.align(size, error) || !in.take(elements.first, count * size, error)) {
    error = fmt::format("{}: {}", field.name, error);
    return false;
  }
  if (field.primitive == Primitive::Bool) {
    // Any byte but 0 is true on the wire; in memory a bool must be exactly 0 or 1.
    for (std::uint32_t i = 0; i < count; ++i)
      elements.first[i] = std::byte{elements.first[i] != std::byte{0}};
  }
  return true;
}

bool decode_message(Reader& in, const Descriptor& type, std::byte* message, std::string& error) {
  for (const Field& field : type.fields)
    if (!decode_field(in, field, message + field.offset, error)) return false;
  return true;
}

}  // namespace

std::size_t cdr_size(const Descriptor& type, const void* message) {
  return encode(type, message, nullptr);
}

std::size_t encode_cdr(const Descriptor& type, const void* message, std::span<std::byte> out) {
  const std::size_t size = cdr_size(type, message);
  if (out.size() < size) return 0;
  return encode(type, message, out.data());
}

void encode_cdr(const Descriptor& type, const void* message, std::vector<std::byte>& out) {
  out.resize(cdr_size(type, message));
  encode(type, message, out.data());
}

std::vector<std::byte> encode_cdr(const Descriptor& type, const void* message) {
  std::vector<std::byte> out;
  encode_cdr(type, message, out);
  return out;
}

std::optional<std::string> decode_cdr(const Descriptor& type, std::span<const std::byte> cdr,
                                      void* message) {
  if (cdr.size() < kHeaderBytes)
    return fmt::format("{} bytes: shorter than the 4-byte CDR header", cdr.size());
  if (cdr[0] != kLittleEndianHeader[0] || cdr[1] != kLittleEndianHeader[1]) {
    return fmt::format("encapsulation {:02x} {:02x} is not plain little-endian CDR (00 01)",
                       std::to_integer<int>(cdr[0]), std::to_integer<int>(cdr[1]));
  }
  Reader in(cdr);
  std::string error;
  in.skip(kHeaderBytes, error);
  if (!decode_message(in, type, static_cast<std::byte*>(message), error)) return error;
  // Up to 3 bytes may pad the payload to a multiple of 4 (RTPS does); more means another type.
  if (in.left() >= 4) {
    return fmt::format("{} bytes left after the end of {}: encoded with a different schema?",
                       in.left(), type.name);
  }
  return std::nullopt;
}

}  // namespace tidal::msg
