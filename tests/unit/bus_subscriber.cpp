#include "bus/subscriber.hpp"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>
#include <filesystem>
#include <fstream>
#include <thread>

#include "bus/error.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "msg/clock.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/domain.hpp"

namespace tidal::bus {
namespace {

using namespace std::chrono_literals;
using msg::Clock;
using msg::SurrogateSample;
using SubscriberTest = testing::PrivateDomain;

Clock at(std::uint64_t t) {
  Clock c;
  c.time_ns = t;
  return c;
}

TEST_F(SubscriberTest, ALateReaderGetsTheLastSample) {
  Publisher<Clock> publisher{"/station/clock"};
  publisher.publish(at(10));
  publisher.publish(at(20));
  Subscriber<Clock> late{"/station/clock"};
  auto sample = late.latest();
  ASSERT_TRUE(sample);
  EXPECT_EQ(sample->time_ns, 20u);
  EXPECT_EQ(sample.seq(), 2u);

  Subscriber<Clock> late_in_order{"/station/clock"};
  auto first = late_in_order.next();
  ASSERT_TRUE(first);
  EXPECT_EQ(first->time_ns, 20u);
  EXPECT_EQ(first.missed_before(), 0u);
  EXPECT_FALSE(late_in_order.next());
}

TEST_F(SubscriberTest, NextReadsEverySampleInOrder) {
  Publisher<Clock> publisher{"/station/clock", {.slots = 8}};
  Subscriber<Clock> reader{"/station/clock"};
  for (std::uint64_t t = 1; t <= 100; ++t) {
    publisher.publish(at(t));
    if (t % 5 == 0) {
      for (std::uint64_t expect = t - 4; expect <= t; ++expect) {
        auto s = reader.next();
        ASSERT_TRUE(s);
        EXPECT_EQ(s->time_ns, expect);
        EXPECT_EQ(s.missed_before(), 0u);
      }
      EXPECT_FALSE(reader.next());
    }
  }
  EXPECT_EQ(reader.missed(), 0u);
}

TEST_F(SubscriberTest, NextCountsExactlyWhatItMissedWhenLapped) {
  Publisher<Clock> publisher{"/station/clock", {.slots = 8}};
  Subscriber<Clock> reader{"/station/clock"};
  for (std::uint64_t t = 1; t <= 50; ++t) publisher.publish(at(t));
  std::uint64_t received = 0;
  std::uint64_t first_seen = 0;
  std::uint64_t missed_total = 0;
  std::uint64_t previous = 0;
  while (auto s = reader.next()) {
    if (first_seen == 0) first_seen = s->time_ns;
    missed_total += s.missed_before();
    EXPECT_GT(s->time_ns, previous);
    previous = s->time_ns;
    ++received;
  }
  EXPECT_EQ(previous, 50u);
  EXPECT_EQ(received + missed_total, 50u);
  EXPECT_EQ(reader.missed(), missed_total);
  EXPECT_GE(received, 7u);  // the ring still held all but the slot being reused
  EXPECT_EQ(missed_total, first_seen - 1);
}

TEST_F(SubscriberTest, WaitTimesOutWithoutSamplesAndWakesOnPublish) {
  Publisher<Clock> publisher{"/station/clock"};
  Subscriber<Clock> reader{"/station/clock"};
  EXPECT_EQ(reader.wait(20ms), WaitResult::Timeout);
  std::thread writer([&] {
    std::this_thread::sleep_for(20ms);
    publisher.publish(at(7));
  });
  EXPECT_EQ(reader.wait(10s), WaitResult::Ready);
  writer.join();
  auto s = reader.next();
  ASSERT_TRUE(s);
  EXPECT_EQ(s->time_ns, 7u);
  EXPECT_EQ(reader.wait(1ms), WaitResult::Timeout);
}

TEST_F(SubscriberTest, WaitsForAPublisherThatDoesNotExistYet) {
  Subscriber<Clock> early{"/station/clock"};
  EXPECT_EQ(early.status(), SubscriberStatus::NoPublisher);
  EXPECT_FALSE(early.latest());
  std::optional<Publisher<Clock>> publisher;
  std::thread writer([&] {
    std::this_thread::sleep_for(30ms);
    publisher.emplace("/station/clock");
    publisher->publish(at(1));
    publisher->publish(at(2));
  });
  ASSERT_EQ(early.wait(10s), WaitResult::Ready);
  writer.join();
  // It was there before the topic: it reads from the first sample on.
  auto first = early.next();
  ASSERT_TRUE(first);
  EXPECT_EQ(first->time_ns, 1u);
  EXPECT_EQ(early.status(), SubscriberStatus::Connected);
}

TEST_F(SubscriberTest, FollowsANewPublisherAfterTheOldOneLeft) {
  Subscriber<Clock> reader{"/station/clock"};
  {
    Publisher<Clock> first{"/station/clock"};
    first.publish(at(1));
    ASSERT_TRUE(reader.next());
  }
  EXPECT_FALSE(reader.latest());
  Publisher<Clock> second{"/station/clock"};
  second.publish(at(5));
  auto s = reader.next();
  ASSERT_TRUE(s);
  EXPECT_EQ(s->time_ns, 5u);
}

TEST_F(SubscriberTest, WaitHandsOverWhatALeavingPublisherLeftUnreadBeforeTheNextOne) {
  Subscriber<Clock> reader{"/station/clock"};
  {
    Publisher<Clock> first{"/station/clock", {.slots = 8}};
    for (std::uint64_t t = 1; t <= 5; ++t) first.publish(at(t));
    ASSERT_EQ(reader.wait(1s), WaitResult::Ready);
    auto one = reader.next();
    ASSERT_TRUE(one);
    EXPECT_EQ(one->time_ns, 1u);
  }
  // The publisher left with 2..5 unread: wait() says so, next() returns them in order.
  std::uint64_t expected = 2;
  while (expected <= 5) {
    ASSERT_EQ(reader.wait(1s), WaitResult::Ready) << "sample " << expected << " was dropped";
    while (auto s = reader.next()) {
      EXPECT_EQ(s->time_ns, expected);
      EXPECT_EQ(s.missed_before(), 0u);
      ++expected;
    }
  }
  EXPECT_EQ(reader.missed(), 0u);
  EXPECT_EQ(reader.wait(10ms), WaitResult::Timeout);
  Publisher<Clock> second{"/station/clock"};
  second.publish(at(9));
  ASSERT_EQ(reader.wait(1s), WaitResult::Ready);
  auto fresh = reader.next();
  ASSERT_TRUE(fresh);
  EXPECT_EQ(fresh->time_ns, 9u);
}

TEST_F(SubscriberTest, ASampleStaysReadableAfterItsPublisherLeft) {
  Subscriber<Clock> reader{"/station/clock"};
  Sample<Clock> held;
  {
    Publisher<Clock> publisher{"/station/clock"};
    publisher.publish(at(42));
    held = reader.latest();
  }
  ASSERT_TRUE(held);
  EXPECT_EQ(held->time_ns, 42u);
}

TEST_F(SubscriberTest, ASchemaMismatchNamesBothSchemas) {
  Publisher<Clock> publisher{"/station/clock"};
  Subscriber<SurrogateSample> wrong{"/station/clock"};
  EXPECT_EQ(wrong.status(), SubscriberStatus::SchemaMismatch);
  EXPECT_EQ(wrong.wait(1ms), WaitResult::Error);
  const std::string& error = wrong.error();
  EXPECT_NE(error.find("tidal_msgs/msg/Clock"), std::string::npos) << error;
  EXPECT_NE(error.find("tidal_msgs/msg/SurrogateSample"), std::string::npos) << error;
  EXPECT_NE(error.find(fmt::format("{:016x}", Clock::descriptor().schema_hash)), std::string::npos);
  EXPECT_NE(error.find(fmt::format("{:016x}", SurrogateSample::descriptor().schema_hash)),
            std::string::npos);
}

TEST_F(SubscriberTest, AForeignOrTruncatedFileIsReportedNotRead) {
  const std::string path = segment_path("/station/clock");
  { std::ofstream(path) << "not a segment"; }
  Subscriber<Clock> reader{"/station/clock"};
  EXPECT_EQ(reader.status(), SubscriberStatus::Broken);
  EXPECT_NE(reader.error().find("not a Tidal segment"), std::string::npos) << reader.error();
  EXPECT_EQ(reader.wait(1ms), WaitResult::Error);
  EXPECT_THROW(Publisher<Clock>{"/station/clock"}, Error);
  ::unlink(path.c_str());

  // A real segment cut short.
  {
    Publisher<Clock> publisher{"/station/clock"};
    const std::string copy = path + "x";
    std::filesystem::copy_file(path, copy);
    ::truncate(copy.c_str(), 8192);
    std::filesystem::rename(copy, path + "_cut");
  }
  std::filesystem::rename(path + "_cut", path);
  Subscriber<Clock> cut{"/station/clock"};
  EXPECT_EQ(cut.status(), SubscriberStatus::Broken);
  EXPECT_NE(cut.error().find("truncated"), std::string::npos) << cut.error();
  ::unlink(path.c_str());
}

}  // namespace
}  // namespace tidal::bus
