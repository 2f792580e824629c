// The serial haptic protocol's frames (libs/haptic/serial_protocol.hpp): the CRC's check value,
// the byte layout docs/haptics.md gives, frames split across reads, noise and damage.
#include "haptic/serial_protocol.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace tidal::haptic::serial {
namespace {

TEST(SerialProtocol, CrcIsCcittFalse) {
  const std::uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(crc16(check), 0x29b1);  // the catalogued check value of CRC-16/CCITT-FALSE
}

TEST(SerialProtocol, StateFrameHasTheDocumentedBytes) {
  std::array<std::uint8_t, kMaxFrame> out{};
  const std::size_t n = encode(StateFrame{.seq = 0x01020304,
                                          .position_um = {-1, 1000, 0x7fffffff},
                                          .buttons = 0x0102,
                                          .flags = FLAG_MOTORS_ON},
                               out);
  ASSERT_EQ(n, 24u);
  const std::vector<std::uint8_t> head(out.begin(), out.begin() + 22);
  const std::vector<std::uint8_t> expected = {0xA5, 1,    19,   4,    3,    2,   1, 0xff,
                                              0xff, 0xff, 0xff, 0xe8, 0x03, 0,   0, 0xff,
                                              0xff, 0xff, 0x7f, 0x02, 0x01, 0x01};
  EXPECT_EQ(head, expected);
  const std::uint16_t crc = crc16(std::span<const std::uint8_t>(out.data() + 1, 21));
  EXPECT_EQ(out[22], crc & 0xff);
  EXPECT_EQ(out[23], crc >> 8);
}

TEST(SerialProtocol, DecodesFramesSplitAnyhowAmongNoiseAndDamage) {
  std::vector<std::uint8_t> stream = {0x00, 0xA5, 0x07};  // noise, a false sync
  std::array<std::uint8_t, kMaxFrame> out{};
  for (std::uint32_t seq = 1; seq <= 5; ++seq) {
    std::size_t n = encode(StateFrame{.seq = seq, .position_um = {int(seq), -2, 3}}, out);
    if (seq == 3) out[10] ^= 0x40;  // damaged: its CRC fails
    stream.insert(stream.end(), out.begin(), out.begin() + long(n));
    n = encode(ForceFrame{.seq = seq, .answers = seq, .force_mn = {-1500, 0, 32767}}, out);
    stream.insert(stream.end(), out.begin(), out.begin() + long(n));
  }
  Decoder decoder;
  std::vector<std::uint32_t> states, forces;
  for (std::size_t at = 0; at < stream.size(); at += 7) {  // 7-byte reads split every frame
    const std::size_t count = std::min<std::size_t>(7, stream.size() - at);
    decoder.feed(
        std::span<const std::uint8_t>(stream.data() + at, count),
        [&](const StateFrame& f) {
          states.push_back(f.seq);
          EXPECT_EQ(f.position_um[0], int(f.seq));
          EXPECT_EQ(f.position_um[1], -2);
        },
        [&](const ForceFrame& f) {
          forces.push_back(f.seq);
          EXPECT_EQ(f.force_mn[0], -1500);
          EXPECT_EQ(f.force_mn[2], 32767);
        });
  }
  EXPECT_EQ(states, (std::vector<std::uint32_t>{1, 2, 4, 5}));
  EXPECT_EQ(forces, (std::vector<std::uint32_t>{1, 2, 3, 4, 5}));
  EXPECT_GE(decoder.dropped_bytes(), 24u + 1u);
}

// Every frame cut short or damaged ahead of a good one: the good one is still decoded, as the
// decoder looks for the next start byte inside the bytes it rejected (a frame's header, its
// payload or its CRC may hold the next frame's start).
TEST(SerialProtocol, KeepsTheGoodFrameThatFollowsACutOrDamagedOne) {
  std::array<std::uint8_t, kMaxFrame> out{};
  std::vector<std::uint8_t> stream;
  const auto state = [&](std::uint32_t seq, std::size_t keep, int damage_at = -1) {
    const std::size_t n = encode(StateFrame{.seq = seq, .position_um = {int(seq), 0, 0}}, out);
    if (damage_at >= 0) out[std::size_t(damage_at)] ^= 0x10;
    stream.insert(stream.end(), out.begin(), out.begin() + long(std::min(n, keep)));
  };
  const auto force = [&](std::uint32_t seq, std::size_t keep) {
    const std::size_t n = encode(ForceFrame{.seq = seq, .answers = seq}, out);
    stream.insert(stream.end(), out.begin(), out.begin() + long(std::min(n, keep)));
  };
  state(1, 24);
  state(100, 2);  // cut after its type: the next start byte comes where its length should
  state(2, 24);
  state(101, 3);  // cut after its length
  state(3, 24);
  force(102, 12);  // a force frame cut in its payload, then a state frame
  state(4, 24);
  state(103, 24, 20);  // damaged payload, then a force frame and a state frame
  force(5, 20);
  state(6, 24);
  state(104, 24, 23);  // damaged CRC
  force(7, 20);
  force(8, 20);
  state(9, 24);
  Decoder decoder;
  std::vector<std::uint32_t> states, forces;
  for (const std::size_t read : {std::size_t(1), std::size_t(7), stream.size()}) {
    states.clear();
    forces.clear();
    decoder = {};
    for (std::size_t at = 0; at < stream.size(); at += read)
      decoder.feed(
          std::span<const std::uint8_t>(stream.data() + at, std::min(read, stream.size() - at)),
          [&](const StateFrame& f) { states.push_back(f.seq); },
          [&](const ForceFrame& f) { forces.push_back(f.seq); });
    EXPECT_EQ(states, (std::vector<std::uint32_t>{1, 2, 3, 4, 6, 9})) << read << "-byte reads";
    EXPECT_EQ(forces, (std::vector<std::uint32_t>{5, 7, 8})) << read << "-byte reads";
    EXPECT_EQ(decoder.dropped_bytes(), 2u + 3u + 12u + 24u + 24u) << read << "-byte reads";
  }
}

TEST(SerialProtocol, ClampsForcesToInt16Millinewtons) {
  EXPECT_EQ(millinewtons(1.2345), 1235);
  EXPECT_EQ(millinewtons(-40), -32767);
  EXPECT_EQ(millinewtons(std::nan("")), 0);
}

}  // namespace
}  // namespace tidal::haptic::serial
