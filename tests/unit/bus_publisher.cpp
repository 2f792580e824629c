#include "bus/publisher.hpp"

#include <gtest/gtest.h>

#include <seccomp.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>
#include <atomic>
#include <csignal>
#include <filesystem>
#include <functional>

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

using Loop = std::function<void()>;

// The first system call that the loop made by `make_loop` makes, run in a forked child under a
// seccomp filter that lets only `allowed` (and the child's exit) through: 0 when it made none,
// -1 when no filter could be set. The loop runs once before the filter: first-use work done.
long first_system_call(const std::vector<int>& allowed, const std::function<Loop()>& make_loop) {
  auto* seen = static_cast<std::atomic<long>*>(
      ::mmap(nullptr, 4096, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0));
  new (seen) std::atomic<long>(0);
  const pid_t child = ::fork();
  if (child == 0) {
    static std::atomic<long>* report = seen;
    Loop loop = make_loop();
    loop();
    struct sigaction on_sigsys {};
    on_sigsys.sa_flags = SA_SIGINFO;
    on_sigsys.sa_sigaction = [](int, siginfo_t* info, void*) {
      report->store(info->si_syscall);
      ::syscall(SYS_exit_group, 0);
    };
    ::sigaction(SIGSYS, &on_sigsys, nullptr);
    scmp_filter_ctx filter = ::seccomp_init(SCMP_ACT_TRAP);
    for (int call : {SCMP_SYS(exit_group), SCMP_SYS(exit), SCMP_SYS(rt_sigreturn)})
      ::seccomp_rule_add(filter, SCMP_ACT_ALLOW, call, 0);
    for (int call : allowed) ::seccomp_rule_add(filter, SCMP_ACT_ALLOW, call, 0);
    if (filter == nullptr || ::seccomp_load(filter) != 0) {
      report->store(-1);
      ::syscall(SYS_exit_group, 0);
    }
    loop();
    ::syscall(SYS_exit_group, 0);  // the publishers' segments stay, as a killed process's do
  }
  ::waitpid(child, nullptr, 0);
  const long first = seen->load();
  ::munmap(seen, 4096);
  return first;
}

TEST_F(PublisherTest, LoanAndPublishMakeNoSystemCallButAFutexWakeWhenSomeoneWaits) {
  constexpr std::size_t kValues = 3 * 32 * 32 * 32;
  const auto publish_both = [] {
    auto clock = std::make_shared<Publisher<Clock>>("/station/clock", PublisherOptions{.slots = 8});
    auto fields = std::make_shared<Publisher<MotionField>>(
        "/model/field", PublisherOptions{.slots = 4, .trailing_capacity = kValues});
    return Loop([clock, fields] {
      for (int i = 0; i < 1000; ++i) {
        auto tick = clock->loan();
        tick->time_ns = static_cast<std::uint64_t>(i);
        clock->publish(std::move(tick));
        auto field = fields->loan();
        field->displacement_mm.resize(kValues);
        field->displacement_mm[0] = static_cast<float>(i);
        fields->publish(std::move(field));
      }
    });
  };
  const long first = first_system_call({}, publish_both);
  if (first == -1) GTEST_SKIP() << "seccomp filters cannot be set here";
  if (first == SYS_clock_gettime)
    GTEST_SKIP() << "clock_gettime is a system call on this machine (its clock source has no "
                    "vDSO), so publish stamps cost one";
  EXPECT_EQ(first, 0) << "system call " << first << " on the publish path with nobody waiting";

  // A reader asleep in wait(), in another process: the first publish wakes it (a futex call),
  // and nothing else is called.
  const pid_t reader = ::fork();
  if (reader == 0) {
    Subscriber<Clock> waiting{"/station/clock"};
    while (true) {
      waiting.wait(std::chrono::seconds(10));
      while (waiting.next()) {
      }
    }
  }
  std::string problem;
  auto segment = Segment::open(segment_path("/station/clock"), Access::Read, problem);
  ASSERT_TRUE(segment) << problem;
  const auto wait_until_asleep = [&] {
    for (int i = 0; i < 10000 && segment->readers().sleeping.load() == 0; ++i) ::usleep(1000);
    return segment->readers().sleeping.load() != 0;
  };
  ASSERT_TRUE(wait_until_asleep()) << "the reader never went to sleep";
  EXPECT_EQ(first_system_call({}, publish_both), SYS_futex) << "the sleeping reader was not woken";
  ASSERT_TRUE(wait_until_asleep());
  EXPECT_EQ(first_system_call({SCMP_SYS(futex)}, publish_both), 0);
  ::kill(reader, SIGKILL);
  ::waitpid(reader, nullptr, 0);
  // The children's topics, taken over and removed.
  Publisher<Clock> clock{"/station/clock", {.slots = 8}};
  Publisher<MotionField> fields{"/model/field", {.slots = 4, .trailing_capacity = kValues}};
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

// TIDAL_REMAP and TIDAL_NAMESPACE, as `tidal launch` sets them for one process.
TEST_F(PublisherTest, PublishesUnderTheNamesTheEnvironmentMapsItsTopicsTo) {
  ::setenv("TIDAL_REMAP", "/station/clock=/replay/clock", 1);
  ::setenv("TIDAL_NAMESPACE", "/trainee2", 1);
  Publisher<Clock> remapped{"/station/clock"};
  Publisher<SurrogateSample> under_namespace{"/breathing/surrogate"};
  ::unsetenv("TIDAL_REMAP");
  ::unsetenv("TIDAL_NAMESPACE");
  EXPECT_EQ(remapped.topic(), "/replay/clock");
  EXPECT_EQ(under_namespace.topic(), "/trainee2/breathing/surrogate");
  remapped.publish(Clock{});
  under_namespace.publish(SurrogateSample{});
  Subscriber<Clock> clock{"/replay/clock"};
  Subscriber<SurrogateSample> surrogate{"/trainee2/breathing/surrogate"};
  Subscriber<Clock> original{"/station/clock"};
  EXPECT_TRUE(clock.latest());
  EXPECT_TRUE(surrogate.latest());
  EXPECT_EQ(original.status(), SubscriberStatus::NoPublisher);
}

TEST_F(PublisherTest, ASubscriberReadsTheNameItsEnvironmentMapsTo) {
  Publisher<Clock> replay{"/replay/clock"};
  replay.publish(Clock{});
  ::setenv("TIDAL_REMAP", "/station/clock=/replay/clock", 1);
  Subscriber<Clock> clock{"/station/clock"};
  ::unsetenv("TIDAL_REMAP");
  EXPECT_EQ(clock.topic(), "/replay/clock");
  EXPECT_TRUE(clock.latest());
}

TEST_F(PublisherTest, RefusesAMalformedRemapNamingTheVariable) {
  ::setenv("TIDAL_REMAP", "/station/clock", 1);
  try {
    Publisher<Clock> clock{"/station/clock"};
    ADD_FAILURE() << "a rule without '=' was taken";
  } catch (const Error& error) {
    EXPECT_NE(std::string(error.what()).find("TIDAL_REMAP"), std::string::npos) << error.what();
  }
  ::unsetenv("TIDAL_REMAP");
}

}  // namespace
}  // namespace tidal::bus
