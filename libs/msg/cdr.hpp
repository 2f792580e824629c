// CDR (XCDR1, little-endian, plain) encoding of any message, as ROS 2, DDS and MCAP
// (message encoding `cdr`) use it: the 4-byte header 00 01 00 00, then the fields in order,
// each primitive aligned to its size counted from the byte after the header, strings as
// uint32 length (with the NUL) + bytes + NUL, T[<=N] and T[] as uint32 count + elements,
// T[N] as N elements. One implementation walks the descriptor of every message type.
//
// Encoding never fails. A size word over its bound (corrupt memory) is encoded as the bound.
// Encoding allocates only in the functions returning or resizing a std::vector; decoding
// allocates only to describe an error.
// All functions may be called from any thread; they touch only their arguments.
#pragma once

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "msg/descriptor.hpp"

namespace tidal::msg {

// Bytes encode_cdr() writes for `message`, a message of `type` (header included).
std::size_t cdr_size(const Descriptor& type, const void* message);

// Writes the encoding of `message` to the start of `out` and returns its size, or returns 0
// and writes nothing when `out` is smaller than cdr_size().
std::size_t encode_cdr(const Descriptor& type, const void* message, std::span<std::byte> out);

// Replaces the contents of `out` with the encoding, reusing its capacity.
void encode_cdr(const Descriptor& type, const void* message, std::vector<std::byte>& out);

std::vector<std::byte> encode_cdr(const Descriptor& type, const void* message);

// Decodes `cdr` into `message`, which must be a valid message of `type` (default-constructed,
// in a Buffer, or a loaned slot). A trailing array takes at most the capacity_ the message
// already has. Returns nullopt on success, else what is wrong and at which field, e.g.
// "header.stamp_ns: truncated: needs 8 bytes at offset 8, 4 left". On failure the message
// is partly overwritten. Never reads outside `cdr` or writes outside the message.
std::optional<std::string> decode_cdr(const Descriptor& type, std::span<const std::byte> cdr,
                                      void* message);

template <Message T>
std::vector<std::byte> encode_cdr(const T& message) {
  return encode_cdr(T::descriptor(), &message);
}

template <Message T>
std::optional<std::string> decode_cdr(std::span<const std::byte> cdr, T& message) {
  return decode_cdr(T::descriptor(), cdr, &message);
}

}  // namespace tidal::msg
