// A test peer: one bus role per invocation, so integration tests run real processes.
//   bus_peer publish TOPIC N [ACK_TOPIC WINDOW]  publish Clock time_ns = 1..N; with an ack
//                                                topic, stay at most WINDOW ahead of the reader
//   bus_peer subscribe TOPIC N [ACK_TOPIC]       read in order until seq N; print a summary
//   bus_peer publish-forever TOPIC SLOTS         publish at ~1 kHz until killed
//   bus_peer hold TOPIC                          borrow the newest sample and sleep; at the
//                                                end say whether it stayed what it was
//   bus_peer stress-publish TOPIC small|large SLOTS   publish unpaced, never waiting, every
//                                                sample filled with a pattern of its sequence
//   bus_peer stress-read TOPIC small|large latest|next  verify every whole sample it gets
// Prints "ready" once set up, and results as key=value lines.
#include <unistd.h>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <thread>

#include "bus/error.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/clock.hpp"
#include "msg/motion_field.hpp"

using namespace std::chrono_literals;
using tidal::bus::Publisher;
using tidal::bus::Subscriber;
using tidal::bus::WaitResult;
using tidal::msg::Clock;
using tidal::msg::MotionField;

namespace {

volatile std::sig_atomic_t stop = 0;

int publish(const std::string& topic, std::uint64_t count, const char* ack_topic,
            std::uint64_t window) {
  Publisher<Clock> publisher{topic};
  std::optional<Subscriber<Clock>> ack;
  if (ack_topic != nullptr) ack.emplace(ack_topic);
  std::printf("ready\n");
  std::fflush(stdout);
  std::uint64_t acknowledged = 0;
  for (std::uint64_t i = 1; i <= count; ++i) {
    while (ack && i > acknowledged + window) {
      if (ack->wait(10s) != WaitResult::Ready) {
        std::fprintf(stderr, "no ack after %llu\n", static_cast<unsigned long long>(acknowledged));
        return 1;
      }
      if (auto a = ack->latest()) acknowledged = a->time_ns;
    }
    Clock tick;
    tick.time_ns = i;
    while (publisher.publish(tick) == 0) std::this_thread::yield();
  }
  std::printf("published=%llu\n", static_cast<unsigned long long>(publisher.published()));
  std::fflush(stdout);
  // Stay until told: leaving would remove the topic before the reader is done.
  while (!stop) std::this_thread::sleep_for(10ms);
  return 0;
}

int subscribe(const std::string& topic, std::uint64_t until, const char* ack_topic) {
  Subscriber<Clock> reader{topic};
  std::optional<Publisher<Clock>> ack;
  if (ack_topic != nullptr) ack.emplace(ack_topic);
  std::printf("ready\n");
  std::fflush(stdout);
  std::uint64_t received = 0, missed = 0, errors = 0, last = 0;
  while (last < until) {
    if (reader.wait(20s) != WaitResult::Ready) {
      std::fprintf(stderr, "timed out at %llu: %s\n", static_cast<unsigned long long>(last),
                   reader.error().c_str());
      break;
    }
    while (auto s = reader.next()) {
      // time_ns carries the sequence the publisher meant: gaps must be what missed_before says.
      if (s->time_ns != s.seq() || s.seq() != last + 1 + s.missed_before()) ++errors;
      missed += s.missed_before();
      last = s.seq();
      ++received;
      if (ack && received % 32 == 0) {
        Clock a;
        a.time_ns = last;
        ack->publish(a);
      }
    }
    if (ack) {
      Clock a;
      a.time_ns = last;
      ack->publish(a);
    }
  }
  std::printf("received=%llu\nmissed=%llu\nerrors=%llu\nlast=%llu\ntotal_missed=%llu\n",
              static_cast<unsigned long long>(received), static_cast<unsigned long long>(missed),
              static_cast<unsigned long long>(errors), static_cast<unsigned long long>(last),
              static_cast<unsigned long long>(reader.missed()));
  return errors == 0 && last == until ? 0 : 1;
}

int publish_forever(const std::string& topic, std::uint32_t slots) {
  Publisher<Clock> publisher{topic, {.slots = slots}};
  bool said_ready = false;
  while (!stop) {
    Clock tick;
    tick.time_ns = publisher.published() + 1;
    publisher.publish(tick);
    if (!said_ready) {
      std::printf("ready\n");
      std::fflush(stdout);
      said_ready = true;
    }
    std::this_thread::sleep_for(1ms);
  }
  return 0;
}

int hold(const std::string& topic) {
  Subscriber<Clock> reader{topic};
  if (reader.wait(10s) != WaitResult::Ready) return 1;
  auto held = reader.latest();
  if (!held) return 1;
  std::printf("ready\nheld=%llu\n", static_cast<unsigned long long>(held.seq()));
  std::fflush(stdout);
  // publish-forever writes its sequence into time_ns: a borrow that was overwritten shows.
  bool intact = true;
  while (!stop) {
    intact = intact && held->time_ns == held.seq();
    std::this_thread::sleep_for(10ms);
  }
  std::printf("intact=%d\n", intact ? 1 : 0);
  return intact ? 0 : 1;
}

// The stress topics: every word of a sample is a function of its sequence number, so a sample
// overwritten while borrowed (a torn read) shows in any word.
constexpr std::size_t kLargeWords = 64 * 1024;  // 256 KiB of displacement

std::uint32_t pattern(std::uint64_t seq, std::size_t word) {
  return static_cast<std::uint32_t>((seq * 0x9e3779b97f4a7c15ull) >> 32) ^
         static_cast<std::uint32_t>(word * 2654435761u);
}

double small_pattern(std::uint64_t seq) {
  return static_cast<double>(pattern(seq, 7));
}

int stress_publish(const std::string& topic, bool large, std::uint32_t slots) {
  std::uint64_t no_slot = 0;
  auto report = [&](std::uint64_t published) {
    std::printf("published=%llu\nno_slot=%llu\n", static_cast<unsigned long long>(published),
                static_cast<unsigned long long>(no_slot));
  };
  if (large) {
    Publisher<MotionField> publisher{topic, {.slots = slots, .trailing_capacity = kLargeWords}};
    std::printf("ready\n");
    std::fflush(stdout);
    while (!stop) {
      auto field = publisher.loan();
      if (!field) {  // every slot borrowed: the publisher never waits, it tries again
        ++no_slot;
        continue;
      }
      const std::uint64_t seq = publisher.published() + 1;
      field->surrogate_seq = seq;
      field->displacement_mm.resize(kLargeWords);
      auto* words = reinterpret_cast<std::uint32_t*>(field->displacement_mm.data());
      for (std::size_t i = 0; i < kLargeWords; ++i) words[i] = pattern(seq, i);
      publisher.publish(std::move(field));
    }
    report(publisher.published());
  } else {
    Publisher<Clock> publisher{topic, {.slots = slots}};
    std::printf("ready\n");
    std::fflush(stdout);
    while (!stop) {
      auto tick = publisher.loan();
      if (!tick) {
        ++no_slot;
        continue;
      }
      const std::uint64_t seq = publisher.published() + 1;
      tick->time_ns = seq;
      tick->rate = small_pattern(seq);
      publisher.publish(std::move(tick));
    }
    report(publisher.published());
  }
  return 0;
}

// True when the whole sample is the one its sequence number says, read twice: once through,
// and again after the time the publisher needs to write a slot.
bool whole(const Clock& tick, std::uint64_t seq) {
  const bool first = tick.time_ns == seq && tick.rate == small_pattern(seq);
  for (int i = 0; i < 200; ++i) __builtin_ia32_pause();
  return first && tick.time_ns == seq && tick.rate == small_pattern(seq);
}

bool whole(const MotionField& field, std::uint64_t seq) {
  if (field.surrogate_seq != seq || field.displacement_mm.size() != kLargeWords) return false;
  const auto* words = reinterpret_cast<const std::uint32_t*>(field.displacement_mm.data());
  for (std::size_t i = 0; i < kLargeWords; ++i)
    if (words[i] != pattern(seq, i)) return false;
  return field.surrogate_seq == seq && words[0] == pattern(seq, 0);
}

template <typename T>
int stress_read(const std::string& topic, bool in_order) {
  Subscriber<T> reader{topic};
  std::printf("ready\n");
  std::fflush(stdout);
  std::uint64_t verified = 0, torn = 0, gap_errors = 0, missed = 0, last = 0;
  auto report = [&] {
    std::printf("progress verified=%llu torn=%llu gap_errors=%llu missed=%llu\n",
                static_cast<unsigned long long>(verified), static_cast<unsigned long long>(torn),
                static_cast<unsigned long long>(gap_errors),
                static_cast<unsigned long long>(missed));
    std::fflush(stdout);
  };
  auto reported = std::chrono::steady_clock::now();
  while (!stop) {
    if (reader.wait(100ms) != WaitResult::Ready) continue;
    while (auto s = in_order ? reader.next() : reader.latest()) {
      if (!whole(*s, s.seq())) {
        ++torn;
        std::printf("torn seq=%llu\n", static_cast<unsigned long long>(s.seq()));
        std::fflush(stdout);
      }
      // In order, every gap is what missed_before says (a new publisher starts again at 1).
      if (in_order && last != 0 && s.seq() > last && s.seq() != last + 1 + s.missed_before())
        ++gap_errors;
      missed += s.missed_before();
      last = s.seq();
      ++verified;
      if (!in_order) break;
    }
    if (std::chrono::steady_clock::now() - reported > 100ms) {
      report();
      reported = std::chrono::steady_clock::now();
    }
  }
  report();
  return torn == 0 && gap_errors == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  std::signal(SIGTERM, [](int) { stop = 1; });
  std::signal(SIGINT, [](int) { stop = 1; });
  if (argc < 3) {
    std::fprintf(stderr, "usage: bus_peer publish|subscribe|publish-forever|hold TOPIC ...\n");
    return 2;
  }
  const std::string mode = argv[1], topic = argv[2];
  try {
    if (mode == "publish" && argc >= 4)
      return publish(topic, std::stoull(argv[3]), argc >= 6 ? argv[4] : nullptr,
                     argc >= 6 ? std::stoull(argv[5]) : 0);
    if (mode == "subscribe" && argc >= 4)
      return subscribe(topic, std::stoull(argv[3]), argc >= 5 ? argv[4] : nullptr);
    if (mode == "publish-forever" && argc >= 4)
      return publish_forever(topic, static_cast<std::uint32_t>(std::stoul(argv[3])));
    if (mode == "hold") return hold(topic);
    if (mode == "stress-publish" && argc >= 5)
      return stress_publish(topic, std::string(argv[3]) == "large",
                            static_cast<std::uint32_t>(std::stoul(argv[4])));
    if (mode == "stress-read" && argc >= 5) {
      const bool in_order = std::string(argv[4]) == "next";
      return std::string(argv[3]) == "large" ? stress_read<MotionField>(topic, in_order)
                                             : stress_read<Clock>(topic, in_order);
    }
  } catch (const tidal::bus::Error& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  std::fprintf(stderr, "bus_peer: bad arguments\n");
  return 2;
}
