// The serial haptic protocol (docs/haptics.md "The serial protocol"): an open binary protocol
// for lab-built force-feedback devices on a serial port (USB CDC) at 1 kHz.
//
//   frame   = 0xA5, type, length, payload[length], crc16 (little-endian)
//   crc16   = CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over type, length and payload
//   type 1, device → host, 19 bytes: uint32 seq, int32 x_um, y_um, z_um, uint16 buttons,
//           uint8 flags (FLAG_MOTORS_ON, FLAG_MOTOR_FAULT)
//   type 2, host → device, 15 bytes: uint32 seq, uint32 answers (the device seq it answers),
//           int16 fx_mn, fy_mn, fz_mn, uint8 flags (FLAG_FORCE_ENABLE)
//   every integer little-endian
//
// The decoder resynchronises on the next 0xA5 inside or after a bad frame and counts what it
// dropped.
// Nothing here allocates or throws: the 1 kHz loop and the emulator both use it.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

namespace tidal::haptic::serial {

inline constexpr std::uint8_t kSync = 0xA5;
inline constexpr std::uint8_t kTypeState = 1;
inline constexpr std::uint8_t kTypeForce = 2;
inline constexpr std::size_t kStatePayload = 19;
inline constexpr std::size_t kForcePayload = 15;
inline constexpr std::size_t kOverhead = 5;  // sync, type, length, crc16
inline constexpr std::size_t kMaxFrame = kOverhead + kStatePayload;

inline constexpr std::uint8_t FLAG_MOTORS_ON = 1;     // state: the motors are powered
inline constexpr std::uint8_t FLAG_MOTOR_FAULT = 2;   // state: the device cut its motors
inline constexpr std::uint8_t FLAG_FORCE_ENABLE = 1;  // force: apply it (0: motors off)

struct StateFrame {
  std::uint32_t seq = 0;
  std::array<std::int32_t, 3> position_um{};
  std::uint16_t buttons = 0;
  std::uint8_t flags = 0;
};

struct ForceFrame {
  std::uint32_t seq = 0;
  std::uint32_t answers = 0;
  std::array<std::int16_t, 3> force_mn{};
  std::uint8_t flags = 0;
};

std::uint16_t crc16(std::span<const std::uint8_t> bytes);

// The bytes of one frame; returns how many were written into `out`.
std::size_t encode(const StateFrame& frame, std::span<std::uint8_t, kMaxFrame> out);
std::size_t encode(const ForceFrame& frame, std::span<std::uint8_t, kMaxFrame> out);

// Reassembles frames from a byte stream that may split, cut short or damage them. A frame is
// rejected at its first wrong byte (start, type, length, CRC); its bytes from the next 0xA5 in
// it on are read again, so a good frame that began inside a rejected one is kept.
class Decoder {
 public:
  // Feeds bytes; calls on_state / on_force for each whole, checked frame.
  template <typename OnState, typename OnForce>
  void feed(std::span<const std::uint8_t> bytes, OnState&& on_state, OnForce&& on_force) {
    for (const std::uint8_t byte : bytes) {
      buffer_[used_++] = byte;  // what is left is a frame's beginning: shorter than kMaxFrame
      for (Head head = check(); head != Head::partial; head = check()) {
        if (head == Head::bad) {
          reject();
          continue;
        }
        if (buffer_[1] == kTypeState)
          on_state(state_of());
        else
          on_force(force_of());
        take(kOverhead + buffer_[2]);
      }
    }
  }
  std::uint64_t dropped_bytes() const { return dropped_; }  // noise and bad frames

 private:
  enum class Head { partial, whole, bad };
  Head check() const;            // what buffer_ begins with
  void reject();                 // drops buffer_'s bytes up to the next 0xA5 after the first
  void take(std::size_t count);  // removes buffer_'s first `count` bytes
  StateFrame state_of() const;
  ForceFrame force_of() const;
  std::array<std::uint8_t, kMaxFrame> buffer_{};
  std::size_t used_ = 0;
  std::uint64_t dropped_ = 0;
};

// mN in int16, clamped to ±32.767 N; µm in int32.
std::int16_t millinewtons(double force_n);

}  // namespace tidal::haptic::serial
