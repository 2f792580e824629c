// tidal-igtlink's messages (services/igtlink/messages.cpp): the needle in Slicer's RAS, the
// 32.32 time, the breathing text, and what libopenigtlink reads back from the packed bytes.
#include <gtest/gtest.h>

#include <igtlMessageHeader.h>
#include <igtlStringMessage.h>
#include <igtlTransformMessage.h>
#include <igtl_header.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "services/igtlink/messages.hpp"

namespace tidal::services::igtlink {
namespace {

msg::NeedleState needle(std::array<double, 3> tip_lps, std::array<double, 3> direction_lps) {
  msg::NeedleState state;
  state.tip_patient_mm = tip_lps;
  state.tip_mm = {1000, 1000, 1000};  // where the tip is in the reference image: not sent
  state.direction = direction_lps;
  return state;
}

// The columns of the rotation are orthonormal and right-handed.
void expect_rotation(const Matrix& m) {
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      double dot = 0;
      for (int row = 0; row < 3; ++row) dot += double(m[row][a]) * m[row][b];
      EXPECT_NEAR(dot, a == b ? 1 : 0, 1e-6) << "columns " << a << ", " << b;
    }
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  EXPECT_NEAR(det, 1, 1e-6);
  EXPECT_EQ(m[3][0], 0);
  EXPECT_EQ(m[3][1], 0);
  EXPECT_EQ(m[3][2], 0);
  EXPECT_EQ(m[3][3], 1);
}

TEST(NeedleToReference, IsTheSeenTipAndTheDirectionInRasWithTheShaftAlongMinusZ) {
  // LPS (10, 20, 30) is 10 mm left, 20 posterior, 30 superior: RAS (-10, -20, 30).
  const auto m = needle_to_reference(needle({10, 20, 30}, {0, 1, 0}));  // posterior
  ASSERT_TRUE(m);
  EXPECT_EQ((*m)[0][3], -10.0f);
  EXPECT_EQ((*m)[1][3], -20.0f);
  EXPECT_EQ((*m)[2][3], 30.0f);
  EXPECT_NEAR((*m)[0][2], 0, 1e-7);  // the needle frame's +z: hub to tip, RAS anterior is -y
  EXPECT_NEAR((*m)[1][2], -1, 1e-7);
  EXPECT_NEAR((*m)[2][2], 0, 1e-7);
  expect_rotation(*m);
}

TEST(NeedleToReference, IsARotationForEveryDirectionIncludingStraightDown) {
  const std::vector<std::array<double, 3>> directions = {
      {0, 0, 1},  {0, 0, -1},           {1, 0, 0},   {0.6, 0, -0.8}, {1e-9, 0, -1},
      {3, -4, 0}, {0.2, 0.3, -0.93273}, {-1, -1, -1}};
  for (const auto& d : directions) {
    const auto m = needle_to_reference(needle({1.5, -2.25, 3}, d));
    ASSERT_TRUE(m) << d[0] << " " << d[1] << " " << d[2];
    const double length = std::hypot(d[0], d[1], d[2]);
    EXPECT_NEAR((*m)[0][2], -d[0] / length, 1e-6);
    EXPECT_NEAR((*m)[1][2], -d[1] / length, 1e-6);
    EXPECT_NEAR((*m)[2][2], d[2] / length, 1e-6);
    expect_rotation(*m);
  }
}

TEST(NeedleToReference, IsNothingForANotFiniteTipOrANullDirection) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(needle_to_reference(needle({nan, 0, 0}, {0, 1, 0})));
  EXPECT_FALSE(needle_to_reference(needle({0, 0, inf}, {0, 1, 0})));
  EXPECT_FALSE(needle_to_reference(needle({0, 0, 0}, {0, nan, 0})));
  EXPECT_FALSE(needle_to_reference(needle({0, 0, 0}, {0, 0, 0})));
  EXPECT_FALSE(needle_to_reference(needle({0, 0, 0}, {1e-12, 0, 0})));
}

TEST(Timestamp, IsThe32Point32FixedPointTimeAndGivesNanosecondsBackExactly) {
  EXPECT_EQ(timestamp_of(1'500'000'000).seconds, 1u);
  EXPECT_EQ(timestamp_of(1'500'000'000).fraction, 0x8000'0000u);
  EXPECT_EQ(timestamp_of(999'999'999).fraction, 0xFFFF'FFFCu);  // 0.999999999 · 2^32, rounded
  for (std::uint64_t ns : {std::uint64_t(0), std::uint64_t(1), std::uint64_t(999'999'999),
                           std::uint64_t(1'700'000'000'123'456'789)})
    EXPECT_EQ(nanoseconds_of(timestamp_of(ns)), ns);
  for (std::uint64_t ns = 1'700'000'000'000'000'000; ns < 1'700'000'000'002'000'000; ns += 997)
    ASSERT_EQ(nanoseconds_of(timestamp_of(ns)), ns);
}

TEST(BreathingText, SaysVolumeFlowPhaseQualityAndSequence) {
  msg::SurrogateSample sample;
  sample.header.seq = 42;
  sample.volume_ml = 512.5;
  sample.flow_ml_s = -120;
  std::string text;
  breathing_text(sample, 10, text);
  EXPECT_EQ(text, "volume_ml=512.5 flow_ml_s=-120.0 phase=exhale quality=good seq=42");
  sample.flow_ml_s = 9.5;
  sample.quality = msg::SurrogateSample::QUALITY_STALE | msg::SurrogateSample::QUALITY_DEVICE_ERROR;
  breathing_text(sample, 10, text);
  EXPECT_EQ(text, "volume_ml=512.5 flow_ml_s=9.5 phase=pause quality=stale+device-error seq=42");
}

TEST(BreathingPhase, IsPauseBelowTheThresholdAndForNaN) {
  EXPECT_STREQ(breathing_phase(10, 10), "inhale");
  EXPECT_STREQ(breathing_phase(-10, 10), "exhale");
  EXPECT_STREQ(breathing_phase(9.99, 10), "pause");
  EXPECT_STREQ(breathing_phase(std::numeric_limits<double>::quiet_NaN(), 10), "pause");
}

// The header of packed bytes, as a client reads it.
igtl::MessageHeader::Pointer header_of(std::span<const std::byte> bytes) {
  auto header = igtl::MessageHeader::New();
  header->InitPack();
  std::memcpy(header->GetPackPointer(), bytes.data(), IGTL_HEADER_SIZE);
  header->Unpack();
  return header;
}

TEST(MessagePacker, PacksATransformThatLibopenigtlinkReadsBackWithAValidCrc) {
  MessagePacker packer;
  const Matrix matrix = *needle_to_reference(needle({10, 20, 30}, {0.6, 0, -0.8}));
  const auto bytes = packer.transform("NeedleToReference", matrix, 1'700'000'000'123'456'789);
  std::vector<std::byte> copy(bytes.begin(), bytes.end());
  ASSERT_EQ(copy.size(), std::size_t(IGTL_HEADER_SIZE + 48));
  const auto header = header_of(copy);
  EXPECT_STREQ(header->GetDeviceType(), "TRANSFORM");
  EXPECT_STREQ(header->GetDeviceName(), "NeedleToReference");
  unsigned int seconds = 0, fraction = 0;
  header->GetTimeStamp(&seconds, &fraction);
  EXPECT_EQ(nanoseconds_of({seconds, fraction}), 1'700'000'000'123'456'789u);

  auto transform = igtl::TransformMessage::New();
  transform->SetMessageHeader(header);
  transform->AllocatePack();
  std::memcpy(transform->GetPackBodyPointer(), copy.data() + IGTL_HEADER_SIZE, 48);
  ASSERT_TRUE(transform->Unpack(1) & igtl::MessageHeader::UNPACK_BODY) << "CRC";
  igtl::Matrix4x4 read;
  transform->GetMatrix(read);
  for (int row = 0; row < 4; ++row)
    for (int column = 0; column < 4; ++column)
      EXPECT_EQ(read[row][column], matrix[row][column]) << row << "," << column;

  copy[IGTL_HEADER_SIZE + 5] ^= std::byte{1};  // the check sees a flipped bit
  transform->SetMessageHeader(header);
  transform->AllocatePack();
  std::memcpy(transform->GetPackBodyPointer(), copy.data() + IGTL_HEADER_SIZE, 48);
  EXPECT_FALSE(transform->Unpack(1) & igtl::MessageHeader::UNPACK_BODY);
}

TEST(MessagePacker, PacksAnAsciiStringThatLibopenigtlinkReadsBack) {
  MessagePacker packer;
  const auto bytes = packer.string("BreathingState", "volume_ml=1.0 phase=pause", 2'000'000'000);
  std::vector<std::byte> copy(bytes.begin(), bytes.end());
  const auto header = header_of(copy);
  EXPECT_STREQ(header->GetDeviceType(), "STRING");
  EXPECT_STREQ(header->GetDeviceName(), "BreathingState");
  auto text = igtl::StringMessage::New();
  text->SetMessageHeader(header);
  text->AllocatePack();
  ASSERT_EQ(std::size_t(text->GetPackBodySize()), copy.size() - IGTL_HEADER_SIZE);
  std::memcpy(text->GetPackBodyPointer(), copy.data() + IGTL_HEADER_SIZE,
              copy.size() - IGTL_HEADER_SIZE);
  ASSERT_TRUE(text->Unpack(1) & igtl::MessageHeader::UNPACK_BODY) << "CRC";
  EXPECT_STREQ(text->GetString(), "volume_ml=1.0 phase=pause");
  EXPECT_EQ(text->GetEncoding(), 3);
}

}  // namespace
}  // namespace tidal::services::igtlink
