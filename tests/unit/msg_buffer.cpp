// msg::Buffer: a message of a run-time type in memory it owns (libs/msg/buffer.hpp).
#include "msg/buffer.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>

#include "msg/all.hpp"
#include "test_msgs/all.hpp"

namespace {

using namespace tidal::msg;

TEST(Buffer, HoldsADefaultMessage) {
  Buffer buffer(*test::find_descriptor("Primitives"));
  EXPECT_EQ(buffer.size(), sizeof(test::Primitives));
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(buffer.data()) % kTrailingAlign, 0u);
  static constexpr test::Primitives defaults{};  // static: its padding is zero too
  EXPECT_EQ(std::memcmp(buffer.data(), &defaults, sizeof defaults), 0);
  EXPECT_EQ(buffer.as<test::Primitives>().label, "it's # not a comment");
}

TEST(Buffer, SetsTheTrailingCapacityAndDefaultsEveryElement) {
  Buffer field(MotionField::descriptor(), 1000);
  EXPECT_EQ(field.trailing_capacity(), 1000u);
  EXPECT_EQ(field.size(), MotionField::descriptor().bytes_with(1000));
  const auto& motion = field.as<MotionField>();
  EXPECT_EQ(motion.displacement_mm.capacity(), 1000u);
  EXPECT_EQ(motion.displacement_mm.size(), 0u);
  EXPECT_EQ(motion.displacement_mm.data()[999], 0.0f);
  EXPECT_EQ(reinterpret_cast<const std::byte*>(motion.displacement_mm.data()),
            static_cast<const std::byte*>(field.data()) + trailing_offset(sizeof(MotionField)));

  Buffer cloud(test::Cloud::descriptor(), 4);
  EXPECT_EQ(cloud.as<test::Cloud>().points.data()[3].weight, 7);
}

TEST(Buffer, IgnoresATrailingCapacityForTypesWithoutATrailingArray) {
  Buffer buffer(Header::descriptor(), 50);
  EXPECT_EQ(buffer.trailing_capacity(), 0u);
  EXPECT_EQ(buffer.size(), sizeof(Header));
}

TEST(Buffer, RefusesToBeViewedAsAnotherType) {
  Buffer buffer(Header::descriptor());
  try {
    buffer.as<Clock>();
    FAIL() << "as<Clock>() on a Header";
  } catch (const std::invalid_argument& error) {
    EXPECT_STREQ(error.what(),
                 "this Buffer holds a tidal_msgs/msg/Header, not a tidal_msgs/msg/Clock");
  }
}

TEST(Buffer, MovesWithItsMessage) {
  Buffer first(Clock::descriptor());
  first.as<Clock>().rate = 2.0;
  Buffer second = std::move(first);
  EXPECT_EQ(second.as<Clock>().rate, 2.0);
  EXPECT_EQ(&second.type(), &Clock::descriptor());
}

}  // namespace
