// The bus across real processes, each test on its own TIDAL_DOMAIN.
#include <gtest/gtest.h>

#include <thread>

#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "bus/segment.hpp"
#include "bus/subscriber.hpp"
#include "msg/clock.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"

namespace tidal::bus {
namespace {

using namespace std::chrono_literals;
using msg::Clock;
using testing::ChildProcess;
using BusProcesses = testing::PrivateDomain;

const std::string kPeer = TIDAL_BUS_PEER;

std::uint64_t number(const std::optional<std::string>& text) {
  EXPECT_TRUE(text.has_value());
  return text ? std::stoull(*text) : ~0ull;
}

TEST_F(BusProcesses, AMillionMessagesArriveInOrderWhenTheReaderKeepsUp) {
  constexpr std::uint64_t kCount = 1'000'000;
  ChildProcess reader({kPeer, "subscribe", "/test/data", std::to_string(kCount), "/test/ack"});
  ASSERT_TRUE(reader.wait_for_line("ready"));
  // The writer stays at most 128 samples ahead of what the reader acknowledged: well within
  // the topic's 256 slots, so the reader keeps up by construction.
  ChildProcess writer({kPeer, "publish", "/test/data", std::to_string(kCount), "/test/ack", "128"});
  EXPECT_EQ(number(reader.value_of("received", 120s)), kCount);
  EXPECT_EQ(number(reader.value_of("missed")), 0u);
  EXPECT_EQ(number(reader.value_of("errors")), 0u);
  EXPECT_EQ(number(reader.value_of("last")), kCount);
  EXPECT_EQ(number(reader.value_of("total_missed")), 0u);
  EXPECT_EQ(reader.wait(), 0);
  writer.signal(SIGTERM);
  EXPECT_EQ(writer.wait(), 0);
}

TEST_F(BusProcesses, AReaderThatFallsBehindIsToldExactlyHowManyItMissed) {
  constexpr std::uint64_t kCount = 20'000;
  ChildProcess reader({kPeer, "subscribe", "/test/data", std::to_string(kCount)});
  ASSERT_TRUE(reader.wait_for_line("ready"));
  reader.signal(SIGSTOP);  // the reader stops reading; the writer does not wait for it
  ChildProcess writer({kPeer, "publish", "/test/data", std::to_string(kCount)});
  EXPECT_EQ(number(writer.value_of("published", 60s)), kCount);
  reader.signal(SIGCONT);
  const std::uint64_t received = number(reader.value_of("received"));
  const std::uint64_t missed = number(reader.value_of("missed"));
  EXPECT_EQ(number(reader.value_of("errors")), 0u);  // every gap equals missed_before
  EXPECT_EQ(number(reader.value_of("last")), kCount);
  EXPECT_EQ(number(reader.value_of("total_missed")), missed);
  EXPECT_EQ(received + missed, kCount);
  EXPECT_GT(missed, kCount / 2);
  EXPECT_EQ(reader.wait(), 0);
  writer.signal(SIGTERM);
  EXPECT_EQ(writer.wait(), 0);
}

TEST_F(BusProcesses, AReaderKilledWhileHoldingABorrowDoesNotStopThePublisherAndItsSlotComesBack) {
  ChildProcess writer({kPeer, "publish-forever", "/test/data", "3"});
  ASSERT_TRUE(writer.wait_for_line("ready"));
  ChildProcess holder({kPeer, "hold", "/test/data"});
  ASSERT_TRUE(holder.wait_for_line("ready"));
  const std::uint64_t held_seq = number(holder.value_of("held"));

  std::string problem;
  auto segment = Segment::open(segment_path("/test/data"), problem);
  ASSERT_TRUE(segment) << problem;
  SegmentHeader& h = segment->header();
  std::optional<std::uint32_t> held_slot;
  for (std::uint32_t s = 0; s < h.slot_count; ++s)
    if (segment->slot(s).seq.load() == held_seq) held_slot = s;
  ASSERT_TRUE(held_slot.has_value());

  holder.signal(SIGKILL);
  EXPECT_EQ(holder.wait(), -SIGKILL);
  const std::uint64_t published_at_kill = seq_of(h.latest.load());
  // Within a few seconds the publisher notices the dead reader and uses its slot again.
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  while (segment->slot(*held_slot).seq.load() == held_seq &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(10ms);
  EXPECT_NE(segment->slot(*held_slot).seq.load(), held_seq) << "the dead reader's slot stayed held";
  while (seq_of(h.latest.load()) < published_at_kill + 20 &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(10ms);
  EXPECT_GE(seq_of(h.latest.load()), published_at_kill + 20) << "the publisher stopped";
  TopicInfo info = inspect_segment(segment_path("/test/data"));
  EXPECT_EQ(info.readers, 0u);
  EXPECT_EQ(info.dead_readers, 0u);
  segment.reset();
  writer.signal(SIGTERM);
  EXPECT_EQ(writer.wait(), 0);
}

TEST_F(BusProcesses, APublisherKilledIsReplacedByItsRestartAndReadersGoOn) {
  Subscriber<Clock> reader{"/test/data"};
  auto first = std::make_unique<ChildProcess>(
      std::vector<std::string>{kPeer, "publish-forever", "/test/data", "8"});
  ASSERT_TRUE(first->wait_for_line("ready"));
  ASSERT_EQ(reader.wait(10s), WaitResult::Ready);
  std::uint64_t last = 0;
  while (auto s = reader.next()) last = s.seq();
  first->signal(SIGKILL);
  EXPECT_EQ(first->wait(), -SIGKILL);
  first.reset();

  // The dead publisher's segment is still there; a restarted publisher takes it over.
  EXPECT_EQ(inspect_segment(segment_path("/test/data")).publisher_alive, false);
  ChildProcess second({kPeer, "publish-forever", "/test/data", "8"});
  ASSERT_TRUE(second.wait_for_line("ready"));
  TopicInfo info = inspect_segment(segment_path("/test/data"));
  EXPECT_EQ(info.publisher_pid, second.pid());
  EXPECT_TRUE(info.publisher_alive);

  std::uint64_t fresh = 0;
  for (int i = 0; i < 50 && fresh < 5; ++i) {
    ASSERT_EQ(reader.wait(10s), WaitResult::Ready) << reader.error();
    while (auto s = reader.next()) {
      EXPECT_GT(s.seq(), last);  // the sequence goes on from where the dead one stopped
      EXPECT_EQ(s->time_ns, s.seq());
      last = s.seq();
      ++fresh;
    }
  }
  EXPECT_GE(fresh, 5u);
  EXPECT_EQ(reader.status(), SubscriberStatus::Connected);
  second.signal(SIGTERM);
  EXPECT_EQ(second.wait(), 0);
}

TEST_F(BusProcesses, ASecondPublisherInAnotherProcessIsRefusedWithTheFirstOnesPid) {
  Publisher<Clock> first{"/test/data"};
  ChildProcess second({kPeer, "publish-forever", "/test/data", "8"});
  EXPECT_EQ(second.wait(), 1);
  // Its stderr went to ours; the message itself is checked in the unit tests. The topic is
  // still ours, untouched.
  EXPECT_EQ(inspect_segment(segment_path("/test/data")).publisher_pid, ::getpid());
}

TEST_F(BusProcesses, AReaderOfAnotherSchemaIsRefused) {
  ChildProcess writer({kPeer, "publish-forever", "/test/data", "8"});
  ASSERT_TRUE(writer.wait_for_line("ready"));
  Subscriber<msg::SurrogateSample> wrong{"/test/data"};
  EXPECT_EQ(wrong.status(), SubscriberStatus::SchemaMismatch);
  EXPECT_NE(wrong.error().find("tidal_msgs/msg/Clock"), std::string::npos) << wrong.error();
  writer.signal(SIGTERM);
  EXPECT_EQ(writer.wait(), 0);
}

}  // namespace
}  // namespace tidal::bus
