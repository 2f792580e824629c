// The bus across real processes, each test on its own TIDAL_DOMAIN.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <random>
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
  auto segment = Segment::open(segment_path("/test/data"), Access::Read, problem);
  ASSERT_TRUE(segment) << problem;
  SegmentHeader& h = segment->header();
  std::optional<std::uint32_t> held_slot;
  for (std::uint32_t s = 0; s < h.slot_count; ++s)
    if (segment->slot(s).seq.load() == held_seq) held_slot = s;
  ASSERT_TRUE(held_slot.has_value());

  holder.signal(SIGKILL);
  EXPECT_EQ(holder.wait(), -SIGKILL);
  const std::uint64_t published_at_kill = seq_of(h.latest.load());
  // The publisher flags the borrowed slot in its way; the next reader that waits finds the
  // dead reader and frees it, and the publisher uses the slot again.
  Subscriber<Clock> waiting{"/test/data"};
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  while (segment->slot(*held_slot).seq.load() == held_seq &&
         std::chrono::steady_clock::now() < deadline) {
    waiting.wait(10ms);
    while (waiting.next()) {
    }
  }
  EXPECT_NE(segment->slot(*held_slot).seq.load(), held_seq) << "the dead reader's slot stayed held";
  while (seq_of(h.latest.load()) < published_at_kill + 20 &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(10ms);
  EXPECT_GE(seq_of(h.latest.load()), published_at_kill + 20) << "the publisher stopped";
  TopicInfo info = inspect_segment(segment_path("/test/data"));
  EXPECT_EQ(info.readers, 1u);  // the waiting one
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

// `unshare -p -f --mount-proc` runs a command as pid 1 of a new PID namespace (root only):
// /proc there shows only that namespace, as in a container that shares /dev/shm with us.
// unshare itself ignores SIGTERM; killed, it sends the command SIGTERM (--kill-child).
std::vector<std::string> in_own_pid_namespace(std::vector<std::string> argv) {
  argv.insert(argv.begin(),
              {"/usr/bin/unshare", "-p", "-f", "--mount-proc", "--kill-child=SIGTERM"});
  return argv;
}

bool can_unshare_pid_namespace() {
  return testing::run(in_own_pid_namespace({"/bin/true"})).exit_code == 0;
}

TEST_F(BusProcesses, AReaderInAnotherPidNamespaceKeepsItsBorrowWhileThePublisherRuns) {
  if (!can_unshare_pid_namespace()) GTEST_SKIP() << "needs root for unshare -p";
  ChildProcess writer({kPeer, "publish-forever", "/test/data", "3"});
  ASSERT_TRUE(writer.wait_for_line("ready"));
  ChildProcess holder(in_own_pid_namespace({kPeer, "hold", "/test/data"}));
  ASSERT_TRUE(holder.wait_for_line("ready"));

  std::string problem;
  auto segment = Segment::open(segment_path("/test/data"), Access::Read, problem);
  ASSERT_TRUE(segment) << problem;
  const ProcessId us = self_process();
  bool seen_from_another_namespace = false;
  for (const auto& entry : segment->readers().readers)
    if (entry.owner.load() != 0)
      seen_from_another_namespace = entry.process.load().pid_namespace != us.pid_namespace;
  EXPECT_TRUE(seen_from_another_namespace);

  // 3 s of publishing at 1 kHz into 3 slots, one of them borrowed, with a waiting reader
  // looking for dead readers whenever the publisher flags the borrowed slot.
  Subscriber<Clock> waiting{"/test/data"};
  const auto until = std::chrono::steady_clock::now() + 3s;
  while (std::chrono::steady_clock::now() < until) {
    waiting.wait(50ms);
    while (waiting.next()) {
    }
    EXPECT_EQ(segment->reclaim_dead_readers(), 0u);
  }
  EXPECT_EQ(segment->dead_reader_count(), 0u);
  EXPECT_GT(seq_of(segment->header().latest.load()), 1000u) << "the publisher stopped";
  holder.signal(SIGKILL);  // unshare, which stops the holder with SIGTERM
  EXPECT_EQ(holder.value_of("intact"), "1") << "the borrowed sample was overwritten";
  writer.signal(SIGTERM);
  EXPECT_EQ(writer.wait(), 0);
}

TEST_F(BusProcesses, APublisherInAnotherPidNamespaceStillRefusesASecondOne) {
  if (!can_unshare_pid_namespace()) GTEST_SKIP() << "needs root for unshare -p";
  ChildProcess first(in_own_pid_namespace({kPeer, "publish-forever", "/test/data", "8"}));
  ASSERT_TRUE(first.wait_for_line("ready"));
  ChildProcess second({kPeer, "publish-forever", "/test/data", "8"},
                      ChildProcess::Stderr::IntoStdout);
  const std::string said = second.read_all();
  EXPECT_EQ(second.wait(), 1);
  EXPECT_NE(said.find("of another PID namespace"), std::string::npos) << said;
  EXPECT_TRUE(inspect_segment(segment_path("/test/data")).publisher_alive);
  first.signal(SIGKILL);  // unshare: the publisher gets SIGTERM and removes its topic
  first.read_all();
  for (int i = 0; i < 500 && std::filesystem::exists(segment_path("/test/data")); ++i)
    std::this_thread::sleep_for(10ms);
}

// Small and large samples, few slots, an unpaced publisher that never waits, readers that
// verify every whole sample, and readers killed and restarted at random: no sample is ever
// read torn, and in-order readers account for every gap.
TEST_F(BusProcesses, StressNoTornReadsWhileReadersAreKilledAndRestarted) {
  struct Topic {
    std::string name, size;
    std::uint32_t slots;
  };
  const std::vector<Topic> topics = {{"/stress/small", "small", 3}, {"/stress/large", "large", 4}};
  std::vector<std::unique_ptr<ChildProcess>> writers;
  for (const auto& t : topics) {
    writers.push_back(std::make_unique<ChildProcess>(std::vector<std::string>{
        kPeer, "stress-publish", t.name, t.size, std::to_string(t.slots)}));
    ASSERT_TRUE(writers.back()->wait_for_line("ready"));
  }
  struct Reader {
    std::vector<std::string> argv;
    std::unique_ptr<ChildProcess> process;
    std::string last_progress;
  };
  std::vector<Reader> readers;
  for (const auto& t : topics)
    for (const char* mode : {"latest", "next", "next"})
      readers.push_back({{kPeer, "stress-read", t.name, t.size, mode}, nullptr, ""});
  std::uint64_t verified = 0, torn = 0, gap_errors = 0, restarts = 0;
  std::vector<std::string> torn_lines;
  auto add_progress = [&](const std::string& line) {
    std::uint64_t v = 0, t = 0, g = 0, m = 0;
    if (std::sscanf(line.c_str(), "progress verified=%lu torn=%lu gap_errors=%lu missed=%lu", &v,
                    &t, &g, &m) == 4) {
      verified += v;
      torn += t;
      gap_errors += g;
    }
  };
  // Reads what a reader wrote; `to_the_end` after it died or was told to stop.
  auto drain = [&](Reader& r, bool to_the_end) {
    while (auto line = r.process->read_line(to_the_end ? 5000ms : 1ms)) {
      if (line->starts_with("progress")) r.last_progress = *line;
      if (line->starts_with("torn")) torn_lines.push_back(*line);
    }
  };
  auto finish = [&](Reader& r, int sig) {
    r.process->signal(sig);
    drain(r, true);
    r.process->wait();
    add_progress(r.last_progress);  // cumulative per process: its last line counts
    r.last_progress.clear();
  };
  for (auto& r : readers) r.process = std::make_unique<ChildProcess>(r.argv);

  std::mt19937 random(20261216);
  const auto until = std::chrono::steady_clock::now() + 8s;
  while (std::chrono::steady_clock::now() < until) {
    for (auto& r : readers) drain(r, false);
    std::this_thread::sleep_for(std::chrono::milliseconds(50 + random() % 250));
    Reader& victim = readers[random() % readers.size()];
    finish(victim, SIGKILL);  // dies holding whatever it borrowed
    victim.process = std::make_unique<ChildProcess>(victim.argv);
    ++restarts;
  }
  for (auto& r : readers) finish(r, SIGTERM);
  std::string published;
  for (auto& w : writers) {
    w->signal(SIGTERM);
    const std::uint64_t count = number(w->value_of("published"));
    const std::uint64_t refused = number(w->value_of("no_slot"));
    published += fmt::format(" {} ({} loans refused)", count, refused);
    EXPECT_EQ(w->wait(), 0);
  }
  std::printf("stress: %lu samples verified, %lu torn, %lu restarts; published%s\n", verified, torn,
              restarts, published.c_str());

  EXPECT_EQ(torn, 0u);
  EXPECT_TRUE(torn_lines.empty()) << torn_lines.size() << " torn, first " << torn_lines.front();
  EXPECT_EQ(gap_errors, 0u);
  EXPECT_GT(verified, 10'000u);
  EXPECT_GE(restarts, 20u);
}

}  // namespace
}  // namespace tidal::bus
