#include "bus/publisher.hpp"

#include <gtest/gtest.h>

#include <sys/stat.h>
#include <filesystem>

#include "bus/error.hpp"
#include "bus/names.hpp"
#include "bus/subscriber.hpp"
#include "msg/clock.hpp"
#include "msg/motion_field.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/domain.hpp"

namespace tidal::bus {
namespace {

using msg::Clock;
using msg::MotionField;
using msg::SurrogateSample;
using PublisherTest = testing::PrivateDomain;

TEST_F(PublisherTest, CreatesAnOwnerOnlySegmentAndRemovesItWhenDestroyed) {
  const std::string path = segment_path("/breathing/surrogate");
  {
    Publisher<SurrogateSample> publisher{"/breathing/surrogate"};
    struct stat st {};
    ASSERT_EQ(::stat(path.c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 0777, 0600u);
  }
  EXPECT_FALSE(std::filesystem::exists(path));
}

TEST_F(PublisherTest, RefusesASecondLivePublisherNamingTheFirstOnesPid) {
  Publisher<SurrogateSample> first{"/breathing/surrogate"};
  try {
    Publisher<SurrogateSample> second{"/breathing/surrogate"};
    FAIL() << "a second publisher was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("process " + std::to_string(::getpid())),
              std::string::npos)
        << e.what();
  }
}

TEST_F(PublisherTest, RejectsInvalidTopicNames) {
  EXPECT_THROW(Publisher<Clock>{"no_slash"}, Error);
  EXPECT_THROW(Publisher<Clock>{"/a//b"}, Error);
}

TEST_F(PublisherTest, NeedsATrailingCapacityForMessagesWithATrailingArray) {
  EXPECT_THROW(Publisher<MotionField>{"/model/field"}, Error);
}

TEST_F(PublisherTest, SequenceNumbersCountFromOne) {
  Publisher<Clock> clock{"/station/clock"};
  EXPECT_EQ(clock.publish(Clock{}), 1u);
  EXPECT_EQ(clock.publish(Clock{}), 2u);
  EXPECT_EQ(clock.published(), 2u);
}

TEST_F(PublisherTest, LoansDefaultConstructedMessagesEvenInAReusedSlot) {
  Publisher<SurrogateSample> publisher{"/breathing/surrogate", {.slots = 3}};
  for (int i = 0; i < 5; ++i) {
    auto loan = publisher.loan();
    ASSERT_TRUE(loan);
    EXPECT_EQ(loan->volume_ml, 0.0);
    EXPECT_EQ(loan->source.view(), "");
    loan->volume_ml = 100 + i;
    loan->source = "sim";
    publisher.publish(std::move(loan));
  }
}

TEST_F(PublisherTest, NeverOverwritesABorrowedSlotAndRefusesToLoanWhenAllAreHeld) {
  Publisher<Clock> publisher{"/station/clock", {.slots = 3}};
  Subscriber<Clock> reader{"/station/clock"};
  Clock tick;
  tick.time_ns = 1;
  publisher.publish(tick);
  auto first = reader.latest();  // slot A held
  tick.time_ns = 2;
  publisher.publish(tick);
  auto second = reader.latest();  // slot B held; B is also the newest
  ASSERT_TRUE(first && second);
  // Slot C is the only one left: one loan succeeds, a second at the same time cannot.
  auto loan = publisher.loan();
  ASSERT_TRUE(loan);
  EXPECT_FALSE(publisher.loan());
  loan->time_ns = 3;
  publisher.publish(std::move(loan));
  // Now C is the newest, A and B are borrowed: nothing may be written.
  EXPECT_FALSE(publisher.loan());
  EXPECT_EQ(first->time_ns, 1u);
  EXPECT_EQ(second->time_ns, 2u);
  first = {};  // gives A back
  auto again = publisher.loan();
  ASSERT_TRUE(again);
  EXPECT_EQ(second->time_ns, 2u);
}

TEST_F(PublisherTest, AnUnpublishedLoanGoesBack) {
  Publisher<Clock> publisher{"/station/clock", {.slots = 3}};
  for (int i = 0; i < 10; ++i) EXPECT_TRUE(publisher.loan());
}

TEST_F(PublisherTest, TrailingArrayHasTheCapacityAskedForAndTravelsInPlace) {
  constexpr std::size_t kValues = 3 * 16 * 16 * 16;
  Publisher<MotionField> fields{"/model/field", {.trailing_capacity = kValues}};
  Subscriber<MotionField> reader{"/model/field"};
  auto field = fields.loan();
  ASSERT_TRUE(field);
  EXPECT_EQ(field->displacement_mm.capacity(), kValues);
  EXPECT_FALSE(field->displacement_mm.resize(kValues + 1));
  ASSERT_TRUE(field->displacement_mm.resize(kValues));
  for (std::size_t i = 0; i < kValues; ++i) field->displacement_mm[i] = 0.5f * i;
  fields.publish(std::move(field));

  auto got = reader.latest();
  ASSERT_TRUE(got);
  ASSERT_EQ(got->displacement_mm.size(), kValues);
  EXPECT_EQ(got->displacement_mm[kValues - 1], 0.5f * (kValues - 1));
}

TEST_F(PublisherTest, DomainsAreIsolated) {
  Publisher<Clock> here{"/station/clock"};
  here.publish(Clock{});
  ::setenv("TIDAL_DOMAIN", (domain_ + "x").c_str(), 1);
  Subscriber<Clock> elsewhere{"/station/clock"};
  EXPECT_EQ(elsewhere.status(), SubscriberStatus::NoPublisher);
  EXPECT_FALSE(elsewhere.latest());
  ::setenv("TIDAL_DOMAIN", domain_.c_str(), 1);
}

}  // namespace
}  // namespace tidal::bus
