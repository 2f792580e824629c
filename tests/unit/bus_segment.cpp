#include "bus/segment.hpp"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>
#include <csignal>
#include <functional>
#include <memory>

#include "bus/error.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/clock.hpp"
#include "support/domain.hpp"

namespace tidal::bus {
namespace {

using msg::Clock;
using SegmentTest = testing::PrivateDomain;

// Runs `body` in a forked child that then stops itself; returns its pid once it has.
pid_t child_that_stops_after(const std::function<void()>& body) {
  const pid_t child = ::fork();
  if (child == 0) {
    body();
    ::raise(SIGSTOP);
    ::_exit(0);
  }
  int status = 0;
  ::waitpid(child, &status, WUNTRACED);
  return child;
}

void kill_child(pid_t child) {
  ::kill(child, SIGKILL);
  ::waitpid(child, nullptr, 0);
}

std::shared_ptr<Segment> open_segment(const std::string& topic, Access access = Access::Read) {
  std::string problem;
  auto segment = Segment::open(segment_path(topic), access, problem);
  EXPECT_TRUE(segment) << problem;
  return segment;
}

Clock tick(std::uint64_t t) {
  Clock c;
  c.time_ns = t;
  return c;
}

// The segment a killed publisher left, removed as `tidal doctor --clean` would.
void remove_left_segment(const std::string& topic) {
  auto segment = open_segment(topic, Access::Write);
  ASSERT_TRUE(segment && segment->try_lock_publisher());
  segment->retire();
}

TEST_F(SegmentTest, APublisherIsAliveExactlyAsLongAsItsProcess) {
  const pid_t child = child_that_stops_after([] {
    static Publisher<Clock> publisher{"/station/clock"};  // never destroyed: killed with it
    publisher.publish(tick(1));
  });
  auto segment = open_segment("/station/clock");
  ASSERT_TRUE(segment);
  EXPECT_TRUE(segment->publisher_alive());  // stopped is alive
  EXPECT_EQ(segment->header().publisher.load().pid, static_cast<std::uint32_t>(child));
  kill_child(child);
  EXPECT_FALSE(segment->publisher_alive());
  segment.reset();
  remove_left_segment("/station/clock");
}

TEST_F(SegmentTest, ADeadReadersEntryIsReclaimedWithItsBorrows) {
  Publisher<Clock> publisher{"/station/clock", {.slots = 3}};
  publisher.publish(tick(1));
  const pid_t child = child_that_stops_after([] {
    static Subscriber<Clock> reader{"/station/clock"};
    static auto held = reader.latest();
  });
  auto segment = open_segment("/station/clock");
  ASSERT_TRUE(segment);
  EXPECT_EQ(segment->reader_count(), 1u);
  EXPECT_EQ(segment->dead_reader_count(), 0u);
  EXPECT_EQ(segment->reclaim_dead_readers(), 0u);  // alive, if stopped
  kill_child(child);
  EXPECT_EQ(segment->dead_reader_count(), 1u);
  EXPECT_EQ(segment->reclaim_dead_readers(), 1u);
  EXPECT_EQ(segment->reader_count(), 0u);
  EXPECT_EQ(segment->readers().active.load(), 0u);
  for (const auto& entry : segment->readers().readers)
    for (const auto& word : entry.borrowed) EXPECT_EQ(word.load(), 0u);
}

TEST_F(SegmentTest, ALiveReaderIsNeverReclaimedWhateverItsEntrySays) {
  Publisher<Clock> publisher{"/station/clock", {.slots = 3}};
  publisher.publish(tick(1));
  const pid_t child = child_that_stops_after([] {
    static Subscriber<Clock> reader{"/station/clock"};
    static auto held = reader.latest();
  });
  auto segment = open_segment("/station/clock", Access::Write);
  ASSERT_TRUE(segment);
  // As a reader in another PID namespace looks from here: a pid that names nobody we see.
  for (auto& entry : segment->readers().readers)
    if (entry.owner.load() != 0) entry.process.store({999'999'999, 12345});
  EXPECT_EQ(segment->dead_reader_count(), 0u);
  EXPECT_EQ(segment->reclaim_dead_readers(), 0u);
  EXPECT_EQ(segment->reader_count(), 1u);
  kill_child(child);
  EXPECT_EQ(segment->reclaim_dead_readers(), 1u);
}

TEST_F(SegmentTest, AReclaimerKilledHalfwayLeavesTheEntryToTheNextOne) {
  Publisher<Clock> publisher{"/station/clock", {.slots = 3}};
  publisher.publish(tick(1));
  const pid_t reader = child_that_stops_after([] {
    static Subscriber<Clock> subscriber{"/station/clock"};
    static auto held = subscriber.latest();
  });
  kill_child(reader);
  auto segment = open_segment("/station/clock");
  ASSERT_TRUE(segment);
  int r = -1;
  for (std::uint32_t i = 0; i < kMaxReaders; ++i)
    if (segment->readers().readers[i].owner.load() != 0) r = static_cast<int>(i);
  ASSERT_GE(r, 0);
  // A reclaimer takes the dead reader's entry (its lock, byte 1 + r) and dies before it is
  // done: the entry still names the dead reader and holds a borrow.
  const std::string path = segment_path("/station/clock");
  const pid_t reclaimer = child_that_stops_after([&] {
    const int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
    struct flock lock {};
    lock.l_type = F_WRLCK;
    lock.l_whence = SEEK_SET;
    lock.l_start = 1 + r;
    lock.l_len = 1;
    if (fd < 0 || ::fcntl(fd, F_OFD_SETLK, &lock) != 0) ::_exit(1);
  });
  EXPECT_EQ(segment->reclaim_dead_readers(), 0u);  // the reclaimer holds it while it lives
  kill_child(reclaimer);
  EXPECT_EQ(segment->reclaim_dead_readers(), 1u);
  EXPECT_EQ(segment->reader_count(), 0u);
  for (const auto& word : segment->readers().readers[r].borrowed) EXPECT_EQ(word.load(), 0u);
}

TEST_F(SegmentTest, AForkedChildsCopyOfASubscriberLeavesItsParentsEntryAlone) {
  Publisher<Clock> publisher{"/station/clock", {.slots = 3}};
  publisher.publish(tick(7));
  auto reader = std::make_unique<Subscriber<Clock>>("/station/clock");
  auto held = reader->latest();
  ASSERT_TRUE(held);
  const pid_t child = ::fork();
  if (child == 0) {
    held = {};
    reader.reset();  // the child's copy goes; the parent's entry must stay
    ::_exit(0);
  }
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);
  auto segment = open_segment("/station/clock");
  ASSERT_TRUE(segment);
  EXPECT_EQ(segment->reader_count(), 1u);
  EXPECT_EQ(segment->dead_reader_count(), 0u);
  std::uint64_t borrowed = 0;
  for (const auto& entry : segment->readers().readers) borrowed |= entry.borrowed[0].load();
  EXPECT_NE(borrowed, 0u) << "the parent's borrow was cleared by its child";
  EXPECT_EQ(held->time_ns, 7u);
}

TEST_F(SegmentTest, ASecondPublisherIsRefusedWhileTheFirstLivesAndTakesOverOnceItDied) {
  const pid_t child = child_that_stops_after([] {
    static Publisher<Clock> publisher{"/station/clock"};
    publisher.publish(tick(1));
  });
  EXPECT_THROW(Publisher<Clock>{"/station/clock"}, Error);
  kill_child(child);
  Publisher<Clock> second{"/station/clock"};
  EXPECT_EQ(second.publish(tick(2)), 2u);  // the sequence goes on
}

TEST_F(SegmentTest, ARetiredFileLeftByAPublisherThatDiedIsReplaced) {
  // A publisher that died between marking its segment retired and removing its name.
  const pid_t child = child_that_stops_after([] {
    static Publisher<Clock> publisher{"/station/clock"};
    std::string problem;
    static auto segment = Segment::open(segment_path("/station/clock"), Access::Write, problem);
    segment->header().retired.store(1);
  });
  kill_child(child);
  Publisher<Clock> next{"/station/clock"};
  EXPECT_EQ(next.publish(tick(2)), 1u);  // a new segment
  Subscriber<Clock> reader{"/station/clock"};
  ASSERT_TRUE(reader.latest());
  EXPECT_EQ(reader.latest()->time_ns, 2u);
}

using SegmentDeathTest = SegmentTest;

TEST_F(SegmentDeathTest, AReaderCannotWriteASampleOrTheHeader) {
  Publisher<Clock> publisher{"/station/clock"};
  publisher.publish(tick(1));
  Subscriber<Clock> reader{"/station/clock"};
  auto sample = reader.latest();
  ASSERT_TRUE(sample);
  EXPECT_DEATH(const_cast<Clock*>(sample.get())->time_ns = 2, "");
  auto segment = open_segment("/station/clock");
  ASSERT_TRUE(segment);
  EXPECT_DEATH(segment->header().latest.store(0), "");
  segment->readers().reclaim_wanted.store(0);  // its own table it may write
  EXPECT_EQ(sample->time_ns, 1u);
}

}  // namespace
}  // namespace tidal::bus
