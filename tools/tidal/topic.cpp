// tidal topic list | info | echo | hz | pub
#include <fmt/format.h>
#include <sys/inotify.h>
#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "base/clock.hpp"
#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "cli.hpp"
#include "msg/buffer.hpp"
#include "msg/descriptor.hpp"
#include "msg/header.hpp"
#include "msg/json.hpp"
#include "program/flags.hpp"
#include "program/output.hpp"

namespace tidal::cli {
namespace {

using namespace std::chrono_literals;
using json = msg::Json;  // keeps fields in declaration order

constexpr double kLongestWaitS = 1e6;  // --wait and --duration: about 11 days at most

// For reading on a terminal: long arrays (a field's voxels) cut to their first `keep` values.
void shorten_arrays(json& value, std::size_t keep) {
  if (value.is_array() && value.size() > keep) {
    const std::size_t total = value.size();
    value.erase(value.begin() + static_cast<std::ptrdiff_t>(keep), value.end());
    value.push_back(fmt::format("... {} values in all", total));
  }
  if (value.is_structured())
    for (auto& element : value) shorten_arrays(element, keep);
}

std::string hex(std::uint64_t value) {
  return fmt::format("{:016x}", value);
}

std::string check_topic(const std::string& topic) {
  if (std::string problem = bus::topic_error(topic); !problem.empty())
    throw BadUsage(fmt::format("'{}' is not a topic name: {}", topic, problem));
  return topic;
}

// The topic's segment as discovery sees it; fails with a useful message if there is none.
bus::TopicInfo find_topic(const std::string& topic) {
  for (auto& info : bus::list_topics(bus::domain()))
    if (info.topic == topic) return info;
  throw Failure(
      fmt::format("no topic {} in domain {}; `tidal topic list` shows the topics "
                  "(TIDAL_DOMAIN selects the domain)",
                  topic, bus::domain()));
}

const msg::Descriptor& type_named(std::string_view name) {
  if (const msg::Descriptor* type = msg::find_descriptor(name)) return *type;
  std::string known;
  for (const msg::Descriptor* d : msg::all_descriptors()) known += fmt::format(" {}", d->name);
  throw BadUsage(fmt::format("no message type '{}'; the types are:{}", name, known));
}

json topic_json(const bus::TopicInfo& info) {
  json row = {{"topic", info.topic},
              {"type", info.type_name},
              {"schema_hash", hex(info.schema_hash)},
              {"publisher_pid", info.publisher_pid},
              {"publisher_alive", info.publisher_alive},
              {"publisher", info.publisher},
              {"published", info.published},
              {"readers", info.readers},
              {"dead_readers", info.dead_readers},
              {"slots", info.slots},
              {"payload_bytes", info.payload_bytes},
              {"segment_bytes", info.segment_bytes},
              {"path", info.path}};
  if (!info.problem.empty()) row["problem"] = info.problem;
  return row;
}

void list(bool as_json) {
  auto topics = bus::list_topics(bus::domain());
  if (as_json) {
    json rows = json::array();
    for (const auto& info : topics) rows.push_back(topic_json(info));
    fmt::print("{}\n", rows.dump());
    return;
  }
  if (topics.empty()) {
    fmt::print("no topics in domain {}\n", bus::domain());
    return;
  }
  fmt::print("{:<28} {:<32} {:<16} {:>8} {:>12} {:>7}\n", "TOPIC", "TYPE", "SCHEMA", "PID",
             "PUBLISHED", "READERS");
  for (const auto& info : topics) {
    if (!info.problem.empty()) {
      fmt::print("{:<28} ! {}\n", info.topic, info.problem);
      continue;
    }
    fmt::print("{:<28} {:<32} {:<16} {:>8} {:>12} {:>7}\n", info.topic, info.type_name,
               hex(info.schema_hash),
               info.publisher_alive ? std::to_string(info.publisher_pid)
                                    : fmt::format("{} dead", info.publisher_pid),
               info.published, info.readers);
  }
}

void info(const std::string& topic, bool as_json) {
  const bus::TopicInfo info = find_topic(check_topic(topic));
  const msg::Descriptor* type = msg::find_descriptor(info.type_name);
  if (as_json) {
    json row = topic_json(info);
    if (type != nullptr) row["schema"] = std::string(type->schema_text);
    fmt::print("{}\n", row.dump());
    return;
  }
  if (!info.problem.empty()) throw Failure(info.problem);
  fmt::print("topic:       {}\n", info.topic);
  fmt::print("type:        {}\n", info.type_name);
  fmt::print("schema hash: {}{}\n", hex(info.schema_hash),
             type == nullptr                         ? ""
             : type->schema_hash == info.schema_hash ? ""
                                                     : " (differs from this build's)");
  fmt::print("publisher:   {} ({})\n", info.publisher,
             info.publisher_alive ? "running" : "gone: `tidal doctor --clean` removes the topic");
  fmt::print("published:   {}\n", info.published);
  fmt::print("readers:     {}{}\n", info.readers,
             info.dead_readers ? fmt::format(" ({} of them dead)", info.dead_readers) : "");
  fmt::print("slots:       {} of {} bytes ({:.1f} MiB in all)\n", info.slots, info.payload_bytes,
             info.segment_bytes / 1048576.0);
  fmt::print("file:        {}\n", info.path);
  if (type != nullptr) fmt::print("schema:\n{}\n", type->schema_text);
}

// Waits until the topic exists and has a sample; fails after `wait_s` seconds (0: only now).
void wait_for_first(bus::RawSubscriber& subscriber, double wait_s) {
  const auto deadline =
      std::chrono::steady_clock::now() +
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(wait_s));
  while (!interrupted) {
    if (subscriber.status() == bus::SubscriberStatus::Broken ||
        subscriber.status() == bus::SubscriberStatus::SchemaMismatch)
      throw Failure(subscriber.error());
    if (subscriber.status() == bus::SubscriberStatus::Connected) return;
    if (std::chrono::steady_clock::now() >= deadline) break;
    subscriber.wait(
        std::min<std::chrono::nanoseconds>(100ms, deadline - std::chrono::steady_clock::now()));
  }
  if (!interrupted) find_topic(subscriber.topic());  // fails with the list hint
}

// The type the topic carries now, as this build knows it; a Failure when it does not.
const msg::Descriptor& carried_type(const bus::RawSubscriber& subscriber) {
  const msg::Descriptor* type = msg::find_descriptor(subscriber.type_name());
  if (type == nullptr || type->schema_hash != subscriber.schema_hash())
    throw Failure(
        fmt::format("topic {} carries {} (schema {}), which this build of tidal does not "
                    "know; use a tidal built from the same messages/",
                    subscriber.topic(), subscriber.type_name(), hex(subscriber.schema_hash())));
  return *type;
}

void print_sample(const msg::Descriptor& type, const bus::RawSample& sample, bool as_json) {
  json value = msg::to_json(type, sample.data());
  if (as_json) {
    fmt::print("{}\n", value.dump(-1, ' ', false, json::error_handler_t::replace));
  } else {
    shorten_arrays(value, 8);
    fmt::print("{}\n---\n", value.dump(2, ' ', false, json::error_handler_t::replace));
  }
  std::fflush(stdout);
}

// Until `count` samples are printed (0: no limit), Ctrl-C, or stdout's reader is gone.
void echo(const std::string& topic, long count, bool as_json, double wait_s) {
  bus::RawSubscriber subscriber{check_topic(topic)};
  wait_for_first(subscriber, wait_s);
  const msg::Descriptor* type = &carried_type(subscriber);
  long printed = 0;
  while (!interrupted && (count == 0 || printed < count) && !program::stdout_reader_gone()) {
    bus::RawSample sample = subscriber.next();
    if (!sample) {
      if (subscriber.wait(200ms) == bus::WaitResult::Error) throw Failure(subscriber.error());
      continue;
    }
    // The sample is of the segment the subscriber is attached to now: a publisher of another
    // type may have taken the topic over since the last one.
    if (subscriber.schema_hash() != type->schema_hash) {
      type = &carried_type(subscriber);
      fmt::print(stderr, "tidal: {} now carries {} (a new publisher): decoding that\n", topic,
                 type->type_name);
    }
    if (sample.missed_before() > 0)
      fmt::print(stderr, "({} samples missed: tidal fell behind)\n", sample.missed_before());
    print_sample(*type, sample, as_json);
    ++printed;
  }
}

// Rate statistics over the publish stamps of a window of samples.
struct RateReport {
  double rate_hz, min_s, max_s, stddev_s;
  std::size_t periods;
};
RateReport rate_of(const std::vector<std::uint64_t>& stamps) {
  std::vector<double> periods;
  for (std::size_t i = 1; i < stamps.size(); ++i)
    periods.push_back((stamps[i] - stamps[i - 1]) * 1e-9);
  double mean = 0;
  for (double p : periods) mean += p;
  mean /= periods.size();
  double variance = 0;
  for (double p : periods) variance += (p - mean) * (p - mean);
  const auto [min, max] = std::minmax_element(periods.begin(), periods.end());
  return {1.0 / mean, *min, *max, std::sqrt(variance / periods.size()), periods.size()};
}

void print_rate(const RateReport& r, bool as_json) {
  if (as_json) {
    fmt::print("{}\n", json{{"rate_hz", r.rate_hz},
                            {"min_s", r.min_s},
                            {"max_s", r.max_s},
                            {"stddev_s", r.stddev_s},
                            {"window", r.periods}}
                           .dump());
  } else {
    fmt::print(
        "average rate: {:.3f} Hz\n  min: {:.6f} s  max: {:.6f} s  std dev: {:.6f} s  window: "
        "{}\n",
        r.rate_hz, r.min_s, r.max_s, r.stddev_s, r.periods);
  }
  std::fflush(stdout);
}

// Says on stderr when the topic went away or came back with another type; the statistics
// start again then, since the stamps are another publisher's.
class TopicWatch {
 public:
  explicit TopicWatch(const bus::RawSubscriber& subscriber)
      : subscriber_(subscriber), schema_hash_(subscriber.schema_hash()) {}
  // True when the topic changed since the last look.
  bool changed() {
    const bool connected = subscriber_.status() == bus::SubscriberStatus::Connected;
    if (!connected && !gone_) {
      fmt::print(stderr, "tidal: {} went away (its publisher stopped); waiting for it\n",
                 subscriber_.topic());
      gone_ = true;
      return true;
    }
    if (connected && (gone_ || subscriber_.schema_hash() != schema_hash_)) {
      fmt::print(stderr, "tidal: {} is published again, carrying {}\n", subscriber_.topic(),
                 subscriber_.type_name());
      gone_ = false;
      schema_hash_ = subscriber_.schema_hash();
      return true;
    }
    return false;
  }

 private:
  const bus::RawSubscriber& subscriber_;
  std::uint64_t schema_hash_;
  bool gone_ = false;
};

// Until `duration_s` seconds pass (0: no limit), Ctrl-C, or stdout's reader is gone.
void hz(const std::string& topic, std::size_t window, double duration_s, bool as_json,
        double wait_s) {
  bus::RawSubscriber subscriber{check_topic(topic)};
  wait_for_first(subscriber, wait_s);
  TopicWatch watch(subscriber);
  std::vector<std::uint64_t> stamps;  // publish times of the last `window` samples
  const auto start = std::chrono::steady_clock::now();
  auto next_report = start + 1s;
  while (!interrupted && !program::stdout_reader_gone()) {
    const auto now = std::chrono::steady_clock::now();
    if (duration_s > 0 && now - start >= std::chrono::duration<double>(duration_s)) break;
    while (bus::RawSample sample = subscriber.next()) {
      if (watch.changed()) stamps.clear();
      stamps.push_back(sample.publish_ns());
      if (stamps.size() > window) stamps.erase(stamps.begin());
    }
    if (watch.changed()) stamps.clear();
    if (now >= next_report) {
      next_report += 1s;
      if (stamps.size() >= 2)
        print_rate(rate_of(stamps), as_json);
      else if (!as_json)
        fmt::print("no new samples\n");
    }
    if (subscriber.wait(std::max<std::chrono::nanoseconds>(
            next_report - std::chrono::steady_clock::now(), 1ms)) == bus::WaitResult::Error)
      throw Failure(subscriber.error());
  }
}

// A message given as JSON, with room for exactly the trailing elements given (at least one).
struct JsonMessage {
  msg::Buffer buffer;
  std::size_t trailing;
  // Like `ros2 topic pub`: a header that the JSON leaves out is stamped at each publish.
  const msg::Field* header_to_stamp;
};

JsonMessage message_from_json(const msg::Descriptor& type, const std::string& text) {
  json value;
  try {
    value = json::parse(text);
  } catch (const json::parse_error& e) {
    throw BadUsage(
        fmt::format("the message is not valid JSON ({}); e.g. "
                    "tidal topic pub /station/clock Clock '{{\"time_ns\": 5}}'",
                    e.what()));
  }
  std::size_t trailing = 1;
  if (type.trailing != nullptr && value.is_object() && value.contains(type.trailing->name) &&
      value[type.trailing->name].is_array())
    trailing = std::max<std::size_t>(value[type.trailing->name].size(), 1);
  msg::Buffer buffer(type, trailing);
  if (auto problem = msg::from_json(type, value, buffer.data()))
    throw BadUsage(fmt::format("the message does not fit {}: {}", type.type_name, *problem));
  const msg::Field* header = nullptr;
  if (!type.fields.empty() && type.fields[0].name == "header" && type.fields[0].nested != nullptr &&
      type.fields[0].nested->name == "Header" && !value.contains("header"))
    header = &type.fields[0];
  return {std::move(buffer), trailing, header};
}

// How long a one-shot publish keeps its topic once a reader has come: the reader may have
// mapped the topic but not read the sample yet.
constexpr auto kLingerAfterReader = 500ms;

// Who opens a topic's file after the publisher made it: a reader attaching (or a look by
// `tidal topic list`). inotify queues every open, so a reader that attaches, reads and leaves
// between two looks at the reader entries is not missed.
class OpenWatch {
 public:
  explicit OpenWatch(const std::string& path) : fd_(::inotify_init1(IN_CLOEXEC | IN_NONBLOCK)) {
    if (fd_ >= 0 && ::inotify_add_watch(fd_, path.c_str(), IN_OPEN) < 0) {
      ::close(fd_);
      fd_ = -1;
    }
  }
  ~OpenWatch() {
    if (fd_ >= 0) ::close(fd_);
  }
  OpenWatch(const OpenWatch&) = delete;
  OpenWatch& operator=(const OpenWatch&) = delete;
  // Whether the file was opened since the last call (always false without inotify).
  bool opened() {
    alignas(inotify_event) char events[4096];
    bool any = false;
    while (fd_ >= 0 && ::read(fd_, events, sizeof events) > 0) any = true;
    return any;
  }

 private:
  int fd_;
};

// A publish of -n messages must be seen: the topic stays until a reader has come (one that was
// there before counts) and kLingerAfterReader more, or until `wait_s` passes.
void wait_for_a_reader(const std::string& topic, OpenWatch& watch, double wait_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(wait_s));
  if (wait_s == 0) return;
  bool came = watch.opened();
  if (!came) {
    const bus::TopicInfo info = bus::inspect_segment(bus::segment_path(topic));
    came = info.readers > info.dead_readers;
    watch.opened();  // that look was ours
  }
  while (!came && !interrupted) {
    if (std::chrono::steady_clock::now() >= deadline) {
      if (wait_s > 0)
        fmt::print(stderr, "tidal: no reader came for {} within {:g} s (--wait); removing it\n",
                   topic, wait_s);
      return;
    }
    sleep_unless_interrupted(std::min(deadline, std::chrono::steady_clock::now() + 10ms));
    came = watch.opened();
  }
  sleep_unless_interrupted(std::chrono::steady_clock::now() + kLingerAfterReader);
}

// `count` messages (0: until Ctrl-C), `rate_hz` a second.
void pub(const std::string& topic, const std::string& type_name, const std::string& text,
         double rate_hz, long count, double wait_s) {
  const msg::Descriptor& type = type_named(type_name);
  const JsonMessage message = message_from_json(type, text);
  bus::RawPublisher publisher{check_topic(topic), type, {.trailing_capacity = message.trailing}};
  std::optional<OpenWatch> watch;  // set before the first publish, so that no reader is missed
  if (count > 0) watch.emplace(bus::segment_path(topic));
  const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(1.0 / rate_hz));
  auto next = std::chrono::steady_clock::now();
  for (long i = 0; !interrupted && (count == 0 || i < count); ++i) {
    bus::RawLoan loan = publisher.loan();
    if (!loan) throw Failure(fmt::format("every slot of {} is borrowed by its readers", topic));
    std::memcpy(loan.data(), message.buffer.data(), message.buffer.size());
    if (message.header_to_stamp != nullptr) {
      auto* stamped = reinterpret_cast<msg::Header*>(loan.data() + message.header_to_stamp->offset);
      stamped->stamp_ns = realtime_ns();
      stamped->seq = static_cast<std::uint64_t>(i) + 1;
    }
    publisher.publish(std::move(loan));
    next += period;
    if (count == 0 || i + 1 < count) sleep_unless_interrupted(next);
  }
  if (count > 0 && !interrupted) wait_for_a_reader(topic, *watch, wait_s);
}

void add_topic_commands(CLI::App& app) {
  CLI::App* topic = app.add_subcommand("topic", "Inspect, print and publish shared-memory topics");
  topic->require_subcommand(1);

  auto* list_cmd = topic->add_subcommand("list", "Topics of this domain (TIDAL_DOMAIN)");
  static bool list_json = false;
  list_cmd->add_flag("--json", list_json, "One JSON array of topics");
  list_cmd->callback([] { list(list_json); });

  auto* info_cmd = topic->add_subcommand("info", "Type, schema, publisher and readers of a topic");
  static std::string info_topic;
  static bool info_json = false;
  info_cmd->add_option("TOPIC", info_topic, "e.g. /breathing/surrogate")->required();
  info_cmd->add_flag("--json", info_json, "One JSON object");
  info_cmd->callback([] { info(info_topic, info_json); });

  auto* echo_cmd = topic->add_subcommand("echo", "Print every sample of a topic, decoded");
  static std::string echo_topic;
  static long echo_count = 0;
  static bool echo_json = false;
  static double echo_wait = 0;
  echo_cmd->add_option("TOPIC", echo_topic, "e.g. /breathing/surrogate")->required();
  echo_cmd->add_option("-n,--count", echo_count, "Stop after N samples (default: until Ctrl-C)")
      ->check(program::integer_in(1, program::kNoLimit));
  echo_cmd->add_flag("--json", echo_json, "One JSON object per line, arrays in full");
  echo_cmd->add_option("--wait", echo_wait, "Seconds to wait for the topic to appear (default 0)")
      ->check(program::number_in(0, kLongestWaitS));
  echo_cmd->callback([] { echo(echo_topic, echo_count, echo_json, echo_wait); });

  auto* hz_cmd = topic->add_subcommand("hz", "Publishing rate of a topic, every second");
  static std::string hz_topic;
  static std::size_t hz_window = 1000;
  static double hz_duration = 0;
  static double hz_wait = 0;
  static bool hz_json = false;
  hz_cmd->add_option("TOPIC", hz_topic)->required();
  hz_cmd->add_option("--window", hz_window, "Samples the statistics cover (default 1000)")
      ->check(program::integer_in(2, 1000000));
  hz_cmd->add_option("--duration", hz_duration, "Stop after this many seconds (default: Ctrl-C)")
      ->check(program::number_above(0, kLongestWaitS));
  hz_cmd->add_option("--wait", hz_wait, "Seconds to wait for the topic to appear (default 0)")
      ->check(program::number_in(0, kLongestWaitS));
  hz_cmd->add_flag("--json", hz_json, "One JSON object per report");
  hz_cmd->callback([] { hz(hz_topic, hz_window, hz_duration, hz_json, hz_wait); });

  auto* pub_cmd = topic->add_subcommand("pub", "Publish a message given as JSON");
  static std::string pub_topic, pub_type, pub_json;
  static double pub_rate = 1.0;
  static long pub_count = 0;
  static double pub_wait = 10;
  pub_cmd->add_option("TOPIC", pub_topic)->required();
  pub_cmd->add_option("TYPE", pub_type, "Message type, e.g. SurrogateSample")->required();
  pub_cmd->add_option("JSON", pub_json, "Field values; missing fields keep their defaults")
      ->required();
  pub_cmd->add_option("-r,--rate", pub_rate, "Messages per second (default 1)")
      ->check(program::number_in(1e-9, 1e6));
  pub_cmd->add_option("-n,--count", pub_count, "Stop after N messages (default: until Ctrl-C)")
      ->check(program::integer_in(1, program::kNoLimit));
  pub_cmd
      ->add_option("--wait", pub_wait,
                   "With -n: seconds to keep the topic after the last message until a reader "
                   "has attached (then 0.5 s more; default 10; 0: remove it at once)")
      ->check(program::number_in(0, kLongestWaitS));
  pub_cmd->callback([] { pub(pub_topic, pub_type, pub_json, pub_rate, pub_count, pub_wait); });
}

const Verb topic_verb{"topic", add_topic_commands};

}  // namespace

}  // namespace tidal::cli
