// `tidal play` as a real process on a private TIDAL_DOMAIN, on logs this test writes: what
// --remap, --loop, --clock, --end and --paused with the terminal's keys put on the bus, read
// back sample by sample.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "bus/subscriber.hpp"
#include "log/writer.hpp"
#include "msg/cdr.hpp"
#include "msg/clock.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"

namespace tidal {
namespace {

using namespace std::chrono_literals;
using testing::ChildProcess;

constexpr std::uint64_t kLogStartNs = 1'700'000'000'000'000'000;

// Every sample of a topic, read in order as it comes (from its first, the reader being older).
template <typename T>
struct Received {
  explicit Received(const std::string& topic) : subscriber(topic) {}
  void poll() {
    while (auto sample = subscriber.next()) samples.push_back(*sample);
  }
  bus::Subscriber<T> subscriber;
  std::vector<T> samples;
};

std::vector<std::uint64_t> seqs_of(const std::vector<msg::SurrogateSample>& samples) {
  std::vector<std::uint64_t> seqs;
  for (const auto& sample : samples) seqs.push_back(sample.header.seq);
  return seqs;
}

std::vector<std::uint64_t> one_to(std::uint64_t last) {
  std::vector<std::uint64_t> seqs;
  for (std::uint64_t seq = 1; seq <= last; ++seq) seqs.push_back(seq);
  return seqs;
}

class Play : public testing::PrivateDomain {
 protected:
  void SetUp() override {
    PrivateDomain::SetUp();
    folder_ = std::filesystem::temp_directory_path() / fmt::format("tidal-play-{}", domain_);
    std::filesystem::remove_all(folder_);
    std::filesystem::create_directories(folder_);
  }
  void TearDown() override {
    if (!HasFailure()) std::filesystem::remove_all(folder_);
    PrivateDomain::TearDown();
  }

  // A log of `count` SurrogateSamples on each topic, header.seq and volume_ml 1, 2, ...,
  // logged `spacing` apart from kLogStartNs.
  std::string write_log(const std::vector<std::string>& topics, int count,
                        std::chrono::nanoseconds spacing) const {
    const std::string file = (folder_ / "run.mcap").string();
    log::Writer writer(file);
    for (const std::string& topic : topics) {
      const auto channel = writer.add_channel(topic, msg::SurrogateSample::descriptor());
      for (int i = 1; i <= count; ++i) {
        msg::SurrogateSample sample;
        sample.header.seq = std::uint64_t(i);
        sample.volume_ml = i;
        const std::uint64_t log_ns = kLogStartNs + std::uint64_t((i - 1) * spacing.count());
        sample.header.stamp_ns = log_ns;
        writer.write({channel, std::uint32_t(i), log_ns, log_ns, msg::encode_cdr(sample)});
      }
    }
    writer.close();
    return file;
  }

  static ChildProcess play(const std::string& file, std::vector<std::string> args,
                           ChildProcess::Stdin stdin_from = ChildProcess::Stdin::Inherit) {
    args.insert(args.begin(), {TIDAL_EXE, "play", file});
    return ChildProcess(args, ChildProcess::Stderr::IntoStdout, stdin_from);
  }

  // Reads until `play` has ended (at most 30 s), then what is left; its exit code.
  template <typename... Topics>
  static int read_until_it_ends(ChildProcess& play, Topics&... topics) {
    const auto deadline = std::chrono::steady_clock::now() + 30s;
    std::optional<int> code;
    while (!code && std::chrono::steady_clock::now() < deadline) {
      (topics.poll(), ...);
      code = play.wait_for(2ms);
    }
    (topics.poll(), ...);
    return code.value_or(-1);
  }

  // Reads until `done` holds (at most 10 s).
  template <typename Done, typename... Topics>
  static bool read_until(Done done, Topics&... topics) {
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (std::chrono::steady_clock::now() < deadline) {
      (topics.poll(), ...);
      if (done()) return true;
      std::this_thread::sleep_for(2ms);
    }
    return false;
  }

  std::filesystem::path folder_;
};

TEST_F(Play, RemapPlaysALogTopicOnAnotherBusTopic) {
  const std::string file = write_log({"/a", "/b"}, 20, 5ms);
  Received<msg::SurrogateSample> a("/a"), b("/b"), c("/c");
  ChildProcess player = play(file, {"--remap", "/a:/c"});
  EXPECT_EQ(read_until_it_ends(player, a, b, c), 0);
  const std::string said = player.read_all(5s);
  ASSERT_EQ(seqs_of(c.samples), one_to(20)) << said;
  EXPECT_EQ(c.samples.back().volume_ml, 20.0);
  EXPECT_EQ(seqs_of(b.samples), one_to(20)) << "a topic not remapped plays on its own name";
  EXPECT_TRUE(a.samples.empty()) << "nothing should be published on the remapped topic";
  EXPECT_TRUE(testing::contains(said, "playing /a as /c")) << said;
  EXPECT_TRUE(testing::contains(said, "published 40 messages")) << said;
}

TEST_F(Play, LoopStartsAgainAtTheLogsStart) {
  const std::string file = write_log({"/a"}, 10, 10ms);  // 90 ms a pass
  Received<msg::SurrogateSample> a("/a");
  ChildProcess player = play(file, {"--loop"});
  EXPECT_TRUE(read_until([&] { return a.samples.size() >= 35; }, a))
      << "a played log without --loop ends after 10 messages: " << a.samples.size();
  player.signal(SIGINT);
  EXPECT_EQ(read_until_it_ends(player, a), 0);
  const std::string said = player.read_all(5s);
  ASSERT_GE(a.samples.size(), 35u) << said;
  for (std::size_t i = 0; i < a.samples.size(); ++i)
    ASSERT_EQ(a.samples[i].header.seq, i % 10 + 1) << "sample " << i << "\n" << said;
  const std::size_t loops = a.samples.size() / 10;
  EXPECT_TRUE(testing::contains(
      said, fmt::format("published {} messages ({} loops)", a.samples.size(), loops)))
      << said;
}

TEST_F(Play, ClockCarriesTheLogTimeOfEachMessage) {
  const std::string file = write_log({"/a"}, 20, 10ms);
  Received<msg::SurrogateSample> a("/a");
  Received<msg::Clock> clock("/station/clock");
  ChildProcess player = play(file, {"--clock"});
  EXPECT_EQ(read_until_it_ends(player, a, clock), 0);
  ASSERT_EQ(a.samples.size(), 20u);
  ASSERT_GE(clock.samples.size(), 20u) << "--clock publishes the log time before each message";
  std::vector<std::uint64_t> message_times;
  for (std::size_t i = 0; i < clock.samples.size(); ++i) {
    const msg::Clock& tick = clock.samples[i];
    EXPECT_EQ(tick.rate, 1.0);
    EXPECT_GE(tick.time_ns, kLogStartNs);
    EXPECT_LE(tick.time_ns, kLogStartNs + 190'000'000);
    if (i > 0) {
      EXPECT_GE(tick.time_ns, clock.samples[i - 1].time_ns) << "tick " << i;
    }
    if ((tick.time_ns - kLogStartNs) % 10'000'000 == 0) message_times.push_back(tick.time_ns);
  }
  for (const msg::SurrogateSample& sample : a.samples)
    EXPECT_NE(std::find(message_times.begin(), message_times.end(), sample.header.stamp_ns),
              message_times.end())
        << "no clock tick with the log time of message " << sample.header.seq;
  EXPECT_EQ(clock.samples.back().time_ns, kLogStartNs + 190'000'000);
}

TEST_F(Play, EndStopsAfterTheMessageAtItsTime) {
  const std::string file = write_log({"/a"}, 20, 10ms);
  Received<msg::SurrogateSample> a("/a");
  ChildProcess player = play(file, {"--end", "0.05"});  // messages at 0, 10, ..., 50 ms
  EXPECT_EQ(read_until_it_ends(player, a), 0);
  const std::string said = player.read_all(5s);
  EXPECT_EQ(seqs_of(a.samples), one_to(6)) << said;
  EXPECT_TRUE(testing::contains(said, "published 6 messages")) << said;
}

// On a terminal: s steps one message, → and ← seek 5 s of log time, space plays.
TEST_F(Play, PausedPlaysOnlyWhatTheKeysAskFor) {
  const std::string file = write_log({"/a"}, 12, 1s);  // log times 0 .. 11 s, seq = 1 + t
  Received<msg::SurrogateSample> a("/a");
  ChildProcess player = play(file, {"--paused", "--rate", "10"}, ChildProcess::Stdin::Terminal);
  ASSERT_TRUE(
      player.wait_for_line("tidal play: space pauses, s steps one message, ← → seek 5 s, "
                           "q stops"))
      << "tidal play should take keys from a terminal";
  std::this_thread::sleep_for(300ms);  // 3 s of log time at --rate 10
  a.poll();
  EXPECT_TRUE(a.samples.empty()) << "--paused published before a key";
  const auto step_to = [&](std::uint64_t seq) {
    const std::size_t before = a.samples.size();
    player.type("s");
    ASSERT_TRUE(read_until([&] { return a.samples.size() > before; }, a)) << "no step";
    std::this_thread::sleep_for(200ms);
    a.poll();
    ASSERT_EQ(a.samples.size(), before + 1) << "s should publish one message and pause";
    EXPECT_EQ(a.samples.back().header.seq, seq);
  };
  step_to(1);
  step_to(2);
  player.type("\x1b[C");  // from 2 s (the next message) to 7 s
  step_to(8);
  player.type("\x1b[D");  // from 8 s to 3 s
  step_to(4);
  player.type(" ");
  EXPECT_EQ(read_until_it_ends(player, a), 0);
  const std::string said = player.read_all(5s);
  EXPECT_EQ(seqs_of(a.samples), (std::vector<std::uint64_t>{1, 2, 8, 4, 5, 6, 7, 8, 9, 10, 11, 12}))
      << said;
  EXPECT_TRUE(testing::contains(said, "stepped to 7.000 s")) << said;
  EXPECT_TRUE(testing::contains(said, "playing at 4.000 s")) << said;
}

TEST_F(Play, QStopsAPausedPlay) {
  const std::string file = write_log({"/a"}, 5, 1s);
  Received<msg::SurrogateSample> a("/a");
  ChildProcess player = play(file, {"--paused"}, ChildProcess::Stdin::Terminal);
  ASSERT_TRUE(
      player.wait_for_line("tidal play: space pauses, s steps one message, ← → seek 5 s, "
                           "q stops"));
  player.type("q");
  EXPECT_EQ(player.wait_for(5s), 0) << "q should end tidal play";
  a.poll();
  EXPECT_TRUE(a.samples.empty());
  EXPECT_TRUE(testing::contains(player.read_all(5s), "published 0 messages"));
}

}  // namespace
}  // namespace tidal
