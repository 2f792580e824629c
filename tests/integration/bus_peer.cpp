// A test peer: one bus role per invocation, so integration tests run real processes.
//   bus_peer publish TOPIC N [ACK_TOPIC WINDOW]  publish Clock time_ns = 1..N; with an ack
//                                                topic, stay at most WINDOW ahead of the reader
//   bus_peer subscribe TOPIC N [ACK_TOPIC]       read in order until seq N; print a summary
//   bus_peer publish-forever TOPIC SLOTS         publish at ~1 kHz until killed
//   bus_peer hold TOPIC                          borrow the newest sample and sleep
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

using namespace std::chrono_literals;
using tidal::bus::Publisher;
using tidal::bus::Subscriber;
using tidal::bus::WaitResult;
using tidal::msg::Clock;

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
  while (!stop) std::this_thread::sleep_for(10ms);
  return 0;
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
  } catch (const tidal::bus::Error& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  std::fprintf(stderr, "bus_peer: bad arguments\n");
  return 2;
}
