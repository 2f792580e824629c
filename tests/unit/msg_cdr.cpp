// CDR encoding and decoding of messages (libs/msg/cdr.hpp). Byte-exact agreement with
// Foxglove's implementation over every type is checked by tests/conformance; these tests pin
// the layout rules on small cases and drive every decoder error path.
#include "msg/cdr.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <random>

#include "msg/all.hpp"
#include "msg/buffer.hpp"
#include "test_msgs/all.hpp"

namespace {

using namespace tidal::msg;

std::vector<std::byte> bytes(std::initializer_list<int> values) {
  std::vector<std::byte> out;
  for (const int value : values) out.push_back(static_cast<std::byte>(value));
  return out;
}

ProcessStatus two_processes() {
  ProcessStatus status;
  status.header = {.stamp_ns = 1'700'000'000'000'000'000, .seq = 42};
  status.station = "abc";
  ProcessEntry first;
  first.name = "spirometry";
  first.pid = 1234;
  first.state = ProcessEntry::STATE_READY;
  ProcessEntry second;
  second.name = "bob";
  second.pid = 0;
  second.state = ProcessEntry::STATE_FAILED;
  second.exit_code = -9;
  status.processes.push_back(first);
  status.processes.push_back(second);
  return status;
}

TEST(Cdr, AlignsEachPrimitiveToItsSizeAfterTheHeader) {
  ProcessEntry entry;
  entry.name = "ab";
  entry.pid = -2;
  entry.state = 3;
  entry.restarts = 0x01020304;
  entry.exit_code = -9;
  EXPECT_EQ(encode_cdr(entry), bytes({
                                   0x00, 0x01, 0x00, 0x00,                  // header
                                   0x03, 0x00, 0x00, 0x00, 'a', 'b', 0x00,  // name, NUL
                                   0x00,                                    // pad to 4
                                   0xfe, 0xff, 0xff, 0xff,                  // pid
                                   0x03,                                    // state
                                   0x00, 0x00, 0x00,                        // pad to 4
                                   0x04, 0x03, 0x02, 0x01,                  // restarts
                                   0xf7, 0xff, 0xff, 0xff,                  // exit_code
                               }));
}

TEST(Cdr, PadsNestedFieldsAndEndsWithoutPadding) {
  test::Point point;
  point.id = 1;
  point.x_mm = 1.5;
  point.weight = -2;
  EXPECT_EQ(encode_cdr(point), bytes({
                                   0x00, 0x01, 0x00, 0x00,                          // header
                                   0x01,                                            // id
                                   0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,        // pad to 8
                                   0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf8, 0x3f,  // x_mm
                                   0xfe, 0xff,                                      // weight
                               }));
}

TEST(Cdr, WritesCountsForSequencesAndNoneForFixedArrays) {
  const test::Arrays arrays;  // the .msg defaults
  EXPECT_EQ(encode_cdr(arrays),
            bytes({
                0x00, 0x01, 0x00, 0x00,                                  // header
                0x01, 0x00, 0x01,                                        // switches[3]
                0x00, 0x03, 0x00, 0x00, 0x00, 0x01, 0x02, 0x03,          // octets: pad, 3, 1 2 3
                0x00, 0x00, 0x00, 0x00, 0x00,                            // pair: pad, 0 0
                0x00, 0x00, 0x00, 0x00,                                  // readings: 0, no pad
                0x00, 0x00, 0x00, 0x00,                                  // counters: 0
                0x02, 0x00, 0x00, 0x00, 'a',  0x00,                      // names[0]
                0x00, 0x00, 0x04, 0x00, 0x00, 0x00, 'b',  ',',  'c', 0,  // names[1]
                0x00, 0x00, 0x00, 0x00,                                  // tags: 0
                0x00, 0x00, 0x00, 0x00, 0,    0,    0,    0,    0,   0, 0, 0, 7, 0,  // corners[0]
                0x00, 0x00, 0x00, 0x00, 0x00, 0x00,                      // corners[1]: id, pad
                0,    0,    0,    0,    0,    0,    0,    0,    7,   0,  //   x_mm, weight
                0x00, 0x00, 0x00, 0x00, 0x00, 0x00,                      // path: pad, 0
                0x00, 0x00, 0x00, 0x00,                                  // samples: 0
            }));
}

TEST(Cdr, SizeMatchesTheEncodingAndTheTypedFormMatchesTheUntyped) {
  const auto status = two_processes();
  const auto encoded = encode_cdr(status);
  EXPECT_EQ(cdr_size(ProcessStatus::descriptor(), &status), encoded.size());
  EXPECT_EQ(encode_cdr(ProcessStatus::descriptor(), &status), encoded);

  std::vector<std::byte> reused(1000, std::byte{0xaa});
  encode_cdr(ProcessStatus::descriptor(), &status, reused);
  EXPECT_EQ(reused, encoded);
}

TEST(Cdr, EncodesIntoASpanOnlyWhenItFits) {
  const auto status = two_processes();
  const auto encoded = encode_cdr(status);
  std::vector<std::byte> out(encoded.size() - 1, std::byte{0x55});
  EXPECT_EQ(encode_cdr(ProcessStatus::descriptor(), &status, std::span(out)), 0u);
  EXPECT_TRUE(
      std::all_of(out.begin(), out.end(), [](std::byte b) { return b == std::byte{0x55}; }));
  out.resize(encoded.size() + 8);
  ASSERT_EQ(encode_cdr(ProcessStatus::descriptor(), &status, std::span(out)), encoded.size());
  EXPECT_TRUE(std::equal(encoded.begin(), encoded.end(), out.begin()));
}

TEST(Cdr, RoundTripsNestedBoundedArraysOfMessages) {
  const auto status = two_processes();
  ProcessStatus decoded;
  ASSERT_EQ(decode_cdr(encode_cdr(status), decoded), std::nullopt);
  EXPECT_EQ(decoded.header.stamp_ns, status.header.stamp_ns);
  EXPECT_EQ(decoded.header.seq, 42u);
  EXPECT_EQ(decoded.station, "abc");
  ASSERT_EQ(decoded.processes.size(), 2u);
  EXPECT_EQ(decoded.processes[0].name, "spirometry");
  EXPECT_EQ(decoded.processes[0].pid, 1234);
  EXPECT_EQ(decoded.processes[1].name, "bob");
  EXPECT_EQ(decoded.processes[1].exit_code, -9);
  EXPECT_EQ(encode_cdr(decoded), encode_cdr(status));
}

TEST(Cdr, RoundTripsExtremeValuesOfEveryPrimitive) {
  test::Primitives original;  // defaults sit at the edges of each range
  original.label = "";
  original.empty_label = "full";
  test::Primitives decoded;
  std::memset(static_cast<void*>(&decoded), 0, sizeof decoded);
  ASSERT_EQ(decode_cdr(encode_cdr(original), decoded), std::nullopt);
  EXPECT_EQ(decoded.flag, true);
  EXPECT_EQ(decoded.huge, INT64_MIN);
  EXPECT_EQ(decoded.huge_unsigned, UINT64_MAX);
  EXPECT_EQ(decoded.medium, INT16_MIN);
  EXPECT_EQ(decoded.ratio, 0.25f);
  EXPECT_EQ(decoded.precise, -1.5e-3);
  EXPECT_EQ(decoded.label, "");
  EXPECT_EQ(decoded.empty_label, "full");
  EXPECT_EQ(encode_cdr(decoded), encode_cdr(original));
}

TEST(Cdr, RoundTripsATrailingArrayWithinTheReceiversCapacity) {
  Buffer field(MotionField::descriptor(), 10);
  auto& motion = field.as<MotionField>();
  motion.header.seq = 7;
  motion.size = {1, 1, 2};
  ASSERT_TRUE(motion.displacement_mm.resize(6));
  for (int i = 0; i < 6; ++i) motion.displacement_mm[i] = 0.5f * static_cast<float>(i) - 1.0f;
  const auto encoded = encode_cdr(motion);

  Buffer exact(MotionField::descriptor(), 6);
  ASSERT_EQ(decode_cdr(MotionField::descriptor(), encoded, exact.data()), std::nullopt);
  const auto& decoded = exact.as<MotionField>();
  EXPECT_EQ(decoded.header.seq, 7u);
  EXPECT_EQ(decoded.displacement_mm.capacity(), 6u);
  ASSERT_EQ(decoded.displacement_mm.size(), 6u);
  EXPECT_EQ(decoded.displacement_mm[5], 1.5f);
  EXPECT_EQ(encode_cdr(decoded), encoded);

  Buffer small(MotionField::descriptor(), 5);
  EXPECT_EQ(decode_cdr(MotionField::descriptor(), encoded, small.data()),
            "displacement_mm: 6 elements exceed the trailing capacity of 5");
}

TEST(Cdr, RoundTripsATrailingArrayOfMessages) {
  Buffer cloud(test::Cloud::descriptor(), 3);
  auto& points = cloud.as<test::Cloud>().points;
  ASSERT_TRUE(points.resize(3));
  points[2].x_mm = -4.25;
  const auto encoded = encode_cdr(cloud.as<test::Cloud>());
  Buffer decoded(test::Cloud::descriptor(), 3);
  ASSERT_EQ(decode_cdr(test::Cloud::descriptor(), encoded, decoded.data()), std::nullopt);
  EXPECT_EQ(decoded.as<test::Cloud>().points[2].x_mm, -4.25);
  EXPECT_EQ(decoded.as<test::Cloud>().points[1].weight, 7);
}

TEST(CdrDecode, RejectsEveryTruncation) {
  const auto encoded = encode_cdr(two_processes());
  for (std::size_t size = 0; size < encoded.size(); ++size) {
    ProcessStatus decoded;
    const auto error = decode_cdr(std::span(encoded).first(size), decoded);
    EXPECT_TRUE(error.has_value()) << "accepted " << size << " of " << encoded.size() << " bytes";
  }
  ProcessStatus decoded;
  EXPECT_EQ(decode_cdr(std::span(encoded).first(10), decoded),
            "header.stamp_ns: truncated: needs 8 bytes at offset 4, 6 left");
  EXPECT_EQ(decode_cdr(std::span(encoded).first(2), decoded),
            "2 bytes: shorter than the 4-byte CDR header");
}

TEST(CdrDecode, RejectsOtherEncapsulations) {
  auto encoded = encode_cdr(two_processes());
  encoded[1] = std::byte{0x00};  // big-endian CDR
  ProcessStatus decoded;
  EXPECT_EQ(decode_cdr(encoded, decoded),
            "encapsulation 00 00 is not plain little-endian CDR (00 01)");
}

TEST(CdrDecode, RejectsACountOverTheBound) {
  ProcessStatus empty;
  auto encoded = encode_cdr(empty);
  // header (16) + station (4 + NUL, padded to 24 after the CDR header) puts the count at 28.
  ASSERT_EQ(encoded.size(), 32u);
  encoded[28] = std::byte{17};
  ProcessStatus decoded;
  EXPECT_EQ(decode_cdr(encoded, decoded), "processes: 17 elements exceed the bound of 16");
}

TEST(CdrDecode, RejectsBadStringsAndSaysWhere) {
  const auto good = encode_cdr(two_processes());
  ProcessStatus decoded;
  constexpr std::size_t kStationLength = 20;  // after the CDR header and the Header
  auto patched = [&](std::size_t at, std::uint32_t value) {
    auto copy = good;
    std::memcpy(copy.data() + at, &value, sizeof value);
    return copy;
  };
  EXPECT_EQ(decode_cdr(patched(kStationLength, 41), decoded),
            "station: string of 40 bytes exceeds string<=32");
  EXPECT_EQ(decode_cdr(patched(kStationLength, 0), decoded),
            "station: string length 0: CDR counts the terminating NUL, so at least 1");

  auto unterminated = good;
  unterminated[kStationLength + 4 + 3] = std::byte{'x'};  // "abc" then its NUL
  EXPECT_EQ(decode_cdr(unterminated, decoded), "station: string is not NUL-terminated");

  // The second entry's name "bob": its NUL is replaced.
  auto nested = good;
  const auto bob = bytes({'b', 'o', 'b', 0});
  const auto at = std::search(nested.begin(), nested.end(), bob.begin(), bob.end());
  ASSERT_NE(at, nested.end());
  at[3] = std::byte{'!'};
  EXPECT_EQ(decode_cdr(nested, decoded), "processes[1].name: string is not NUL-terminated");
}

TEST(CdrDecode, AcceptsPaddingButNotTrailingData) {
  auto encoded = encode_cdr(two_processes());
  ProcessStatus decoded;
  encoded.resize(encoded.size() + 3);
  EXPECT_EQ(decode_cdr(encoded, decoded), std::nullopt);
  encoded.resize(encoded.size() + 1);
  EXPECT_EQ(decode_cdr(encoded, decoded),
            "4 bytes left after the end of ProcessStatus: encoded with a different schema?");
}

TEST(CdrDecode, ReadsAnyNonZeroBoolAsTrue) {
  test::Primitives primitives;
  primitives.flag = false;
  auto encoded = encode_cdr(primitives);
  encoded[4] = std::byte{2};
  ASSERT_EQ(decode_cdr(encoded, primitives), std::nullopt);
  EXPECT_TRUE(primitives.flag);
  EXPECT_EQ(encode_cdr(primitives)[4], std::byte{1});
}

TEST(CdrDecode, SurvivesCorruptInput) {
  Buffer source(test::Arrays::descriptor(), 7);
  auto& arrays = source.as<test::Arrays>();
  arrays.tags.push_back({});
  arrays.tags[0] = "tag";
  ASSERT_TRUE(arrays.samples.resize(7));
  const auto good = encode_cdr(arrays);

  std::mt19937 random(12345);
  Buffer target(test::Arrays::descriptor(), 7);
  int accepted = 0;
  for (int round = 0; round < 3000; ++round) {
    auto corrupt = good;
    const int flips = 1 + static_cast<int>(random() % 4);
    for (int i = 0; i < flips; ++i)
      corrupt[random() % corrupt.size()] = static_cast<std::byte>(random());
    if (random() % 3 == 0) corrupt.resize(random() % corrupt.size());
    if (!decode_cdr(test::Arrays::descriptor(), corrupt, target.data())) {
      ++accepted;  // whatever it decoded must be a valid message again
      EXPECT_LE(cdr_size(test::Arrays::descriptor(), target.data()), 4096u);
    }
  }
  EXPECT_GT(accepted, 0);  // flips of plain numbers are still valid messages
}

}  // namespace
