#include "haptic/serial_protocol.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace tidal::haptic::serial {

namespace {

void put_u32(std::uint8_t* at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) at[i] = std::uint8_t(v >> (8 * i));
}
void put_u16(std::uint8_t* at, std::uint16_t v) {
  at[0] = std::uint8_t(v);
  at[1] = std::uint8_t(v >> 8);
}
std::uint32_t get_u32(const std::uint8_t* at) {
  return std::uint32_t(at[0]) | std::uint32_t(at[1]) << 8 | std::uint32_t(at[2]) << 16 |
         std::uint32_t(at[3]) << 24;
}
std::uint16_t get_u16(const std::uint8_t* at) {
  return std::uint16_t(at[0] | at[1] << 8);
}

std::size_t finish(std::uint8_t type, std::size_t payload, std::span<std::uint8_t, kMaxFrame> out) {
  out[0] = kSync;
  out[1] = type;
  out[2] = std::uint8_t(payload);
  put_u16(&out[3 + payload], crc16(std::span<const std::uint8_t>(out.data() + 1, payload + 2)));
  return payload + kOverhead;
}

}  // namespace

std::uint16_t crc16(std::span<const std::uint8_t> bytes) {
  std::uint16_t crc = 0xffff;
  for (const std::uint8_t byte : bytes) {
    crc ^= std::uint16_t(byte << 8);
    for (int bit = 0; bit < 8; ++bit)
      crc = (crc & 0x8000) ? std::uint16_t((crc << 1) ^ 0x1021) : std::uint16_t(crc << 1);
  }
  return crc;
}

std::size_t encode(const StateFrame& frame, std::span<std::uint8_t, kMaxFrame> out) {
  std::uint8_t* p = out.data() + 3;
  put_u32(p, frame.seq);
  for (int axis = 0; axis < 3; ++axis)
    put_u32(p + 4 + 4 * axis, std::uint32_t(frame.position_um[std::size_t(axis)]));
  put_u16(p + 16, frame.buttons);
  p[18] = frame.flags;
  return finish(kTypeState, kStatePayload, out);
}

std::size_t encode(const ForceFrame& frame, std::span<std::uint8_t, kMaxFrame> out) {
  std::uint8_t* p = out.data() + 3;
  put_u32(p, frame.seq);
  put_u32(p + 4, frame.answers);
  for (int axis = 0; axis < 3; ++axis)
    put_u16(p + 8 + 2 * axis, std::uint16_t(frame.force_mn[std::size_t(axis)]));
  p[14] = frame.flags;
  return finish(kTypeForce, kForcePayload, out);
}

Decoder::Head Decoder::check() const {
  if (used_ == 0) return Head::partial;
  if (buffer_[0] != kSync) return Head::bad;
  if (used_ < 2) return Head::partial;
  if (buffer_[1] != kTypeState && buffer_[1] != kTypeForce) return Head::bad;
  if (used_ < 3) return Head::partial;
  const std::size_t payload = buffer_[1] == kTypeState ? kStatePayload : kForcePayload;
  if (buffer_[2] != payload) return Head::bad;
  if (used_ < payload + kOverhead) return Head::partial;
  const bool intact = crc16(std::span<const std::uint8_t>(buffer_.data() + 1, payload + 2)) ==
                      get_u16(&buffer_[3 + payload]);
  return intact ? Head::whole : Head::bad;
}

void Decoder::reject() {
  std::size_t next = 1;
  while (next < used_ && buffer_[next] != kSync) ++next;
  dropped_ += next;
  take(next);
}

void Decoder::take(std::size_t count) {
  std::memmove(buffer_.data(), buffer_.data() + count, used_ - count);
  used_ -= count;
}

StateFrame Decoder::state_of() const {
  const std::uint8_t* p = buffer_.data() + 3;
  StateFrame frame;
  frame.seq = get_u32(p);
  for (int axis = 0; axis < 3; ++axis)
    frame.position_um[std::size_t(axis)] = std::int32_t(get_u32(p + 4 + 4 * axis));
  frame.buttons = get_u16(p + 16);
  frame.flags = p[18];
  return frame;
}

ForceFrame Decoder::force_of() const {
  const std::uint8_t* p = buffer_.data() + 3;
  ForceFrame frame;
  frame.seq = get_u32(p);
  frame.answers = get_u32(p + 4);
  for (int axis = 0; axis < 3; ++axis)
    frame.force_mn[std::size_t(axis)] = std::int16_t(get_u16(p + 8 + 2 * axis));
  frame.flags = p[14];
  return frame;
}

std::int16_t millinewtons(double force_n) {
  if (!std::isfinite(force_n)) return 0;
  return std::int16_t(std::lround(std::clamp(force_n * 1000.0, -32767.0, 32767.0)));
}

}  // namespace tidal::haptic::serial
