// tidal topic list | info | echo | hz | pub
#include <fmt/format.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "cli.hpp"
#include "msg/buffer.hpp"
#include "msg/descriptor.hpp"
#include "msg/header.hpp"
#include "msg/json.hpp"

namespace tidal::cli {
namespace {

using namespace std::chrono_literals;
using json = msg::Json;  // keeps fields in declaration order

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
  fmt::print("publisher:   pid {} ({})\n", info.publisher_pid,
             info.publisher_alive ? "running" : "dead: `tidal doctor`");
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

void echo(const std::string& topic, long count, bool as_json, double wait_s) {
  bus::RawSubscriber subscriber{check_topic(topic)};
  wait_for_first(subscriber, wait_s);
  const msg::Descriptor* type = msg::find_descriptor(subscriber.type_name());
  if (type == nullptr || type->schema_hash != subscriber.schema_hash())
    throw Failure(
        fmt::format("topic {} carries {} (schema {}), which this build of tidal does not "
                    "know; use a tidal built from the same messages/",
                    topic, subscriber.type_name(), hex(subscriber.schema_hash())));
  long printed = 0;
  while (!interrupted && (count <= 0 || printed < count)) {
    bus::RawSample sample = subscriber.next();
    if (!sample) {
      subscriber.wait(200ms);
      continue;
    }
    if (sample.missed_before() > 0)
      fmt::print(stderr, "({} samples missed: tidal fell behind)\n", sample.missed_before());
    json value = msg::to_json(*type, sample.data());
    if (as_json) {
      fmt::print("{}\n", value.dump(-1, ' ', false, json::error_handler_t::replace));
    } else {
      shorten_arrays(value, 8);
      fmt::print("{}\n---\n", value.dump(2, ' ', false, json::error_handler_t::replace));
    }
    std::fflush(stdout);
    ++printed;
  }
}

void hz(const std::string& topic, std::size_t window, double duration_s, bool as_json,
        double wait_s) {
  bus::RawSubscriber subscriber{check_topic(topic)};
  wait_for_first(subscriber, wait_s);
  std::vector<std::uint64_t> stamps;  // publish times of the last `window` samples
  const auto start = std::chrono::steady_clock::now();
  auto next_report = start + 1s;
  while (!interrupted) {
    const auto now = std::chrono::steady_clock::now();
    if (duration_s > 0 && now - start >= std::chrono::duration<double>(duration_s)) break;
    while (bus::RawSample sample = subscriber.next()) {
      stamps.push_back(sample.publish_ns());
      if (stamps.size() > window) stamps.erase(stamps.begin());
    }
    if (now >= next_report) {
      next_report += 1s;
      if (stamps.size() < 2) {
        if (!as_json) fmt::print("no new samples\n");
        continue;
      }
      std::vector<double> periods;
      for (std::size_t i = 1; i < stamps.size(); ++i)
        periods.push_back((stamps[i] - stamps[i - 1]) * 1e-9);
      double mean = 0;
      for (double p : periods) mean += p;
      mean /= periods.size();
      double variance = 0;
      for (double p : periods) variance += (p - mean) * (p - mean);
      const double stddev = std::sqrt(variance / periods.size());
      const auto [min, max] = std::minmax_element(periods.begin(), periods.end());
      if (as_json) {
        fmt::print("{}\n", json{{"rate_hz", 1.0 / mean},
                                {"min_s", *min},
                                {"max_s", *max},
                                {"stddev_s", stddev},
                                {"window", periods.size()}}
                               .dump());
      } else {
        fmt::print(
            "average rate: {:.3f} Hz\n  min: {:.6f} s  max: {:.6f} s  std dev: {:.6f} s  window: "
            "{}\n",
            1.0 / mean, *min, *max, stddev, periods.size());
      }
      std::fflush(stdout);
    }
    subscriber.wait(
        std::max<std::chrono::nanoseconds>(next_report - std::chrono::steady_clock::now(), 1ms));
  }
}

void pub(const std::string& topic, const std::string& type_name, const std::string& text,
         double rate_hz, long count) {
  const msg::Descriptor& type = type_named(type_name);
  json value;
  try {
    value = json::parse(text);
  } catch (const json::parse_error& e) {
    throw BadUsage(
        fmt::format("the message is not valid JSON ({}); e.g. "
                    "tidal topic pub /station/clock Clock '{{\"time_ns\": 5}}'",
                    e.what()));
  }
  // A topic made here has room for exactly the trailing elements given (at least one).
  std::size_t trailing = 1;
  if (type.trailing != nullptr && value.is_object() && value.contains(type.trailing->name) &&
      value[type.trailing->name].is_array())
    trailing = std::max<std::size_t>(value[type.trailing->name].size(), 1);
  msg::Buffer message(type, trailing);
  if (auto problem = msg::from_json(type, value, message.data()))
    throw BadUsage(fmt::format("the message does not fit {}: {}", type.type_name, *problem));
  if (rate_hz <= 0) throw BadUsage("--rate must be above 0 Hz");

  // Like `ros2 topic pub`: a message with a header that the JSON leaves out is stamped now.
  const msg::Field* header = nullptr;
  if (!type.fields.empty() && type.fields[0].name == "header" && type.fields[0].nested != nullptr &&
      type.fields[0].nested->name == "Header" && !value.contains("header"))
    header = &type.fields[0];

  bus::RawPublisher publisher{check_topic(topic), type, {.trailing_capacity = trailing}};
  const auto period = std::chrono::duration<double>(1.0 / rate_hz);
  auto next = std::chrono::steady_clock::now();
  for (long i = 0; !interrupted && (count <= 0 || i < count); ++i) {
    bus::RawLoan loan = publisher.loan();
    if (!loan) throw Failure(fmt::format("every slot of {} is borrowed by its readers", topic));
    std::memcpy(loan.data(), message.data(), message.size());
    if (header != nullptr) {
      auto* stamped = reinterpret_cast<msg::Header*>(loan.data() + header->offset);
      stamped->stamp_ns = bus::realtime_ns();
      stamped->seq = static_cast<std::uint64_t>(i) + 1;
    }
    publisher.publish(std::move(loan));
    next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    if (count <= 0 || i + 1 < count) std::this_thread::sleep_until(next);
  }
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
  echo_cmd->add_option("-n,--count", echo_count, "Stop after N samples (default: until Ctrl-C)");
  echo_cmd->add_flag("--json", echo_json, "One JSON object per line, arrays in full");
  echo_cmd->add_option("--wait", echo_wait, "Seconds to wait for the topic to appear (default 0)");
  echo_cmd->callback([] { echo(echo_topic, echo_count, echo_json, echo_wait); });

  auto* hz_cmd = topic->add_subcommand("hz", "Publishing rate of a topic, every second");
  static std::string hz_topic;
  static std::size_t hz_window = 1000;
  static double hz_duration = 0;
  static double hz_wait = 0;
  static bool hz_json = false;
  hz_cmd->add_option("TOPIC", hz_topic)->required();
  hz_cmd->add_option("--window", hz_window, "Samples the statistics cover (default 1000)")
      ->check(CLI::Range(2, 1000000));
  hz_cmd->add_option("--duration", hz_duration, "Stop after this many seconds (default: Ctrl-C)");
  hz_cmd->add_option("--wait", hz_wait, "Seconds to wait for the topic to appear (default 0)");
  hz_cmd->add_flag("--json", hz_json, "One JSON object per report");
  hz_cmd->callback([] { hz(hz_topic, hz_window, hz_duration, hz_json, hz_wait); });

  auto* pub_cmd = topic->add_subcommand("pub", "Publish a message given as JSON");
  static std::string pub_topic, pub_type, pub_json;
  static double pub_rate = 1.0;
  static long pub_count = 0;
  pub_cmd->add_option("TOPIC", pub_topic)->required();
  pub_cmd->add_option("TYPE", pub_type, "Message type, e.g. SurrogateSample")->required();
  pub_cmd->add_option("JSON", pub_json, "Field values; missing fields keep their defaults")
      ->required();
  pub_cmd->add_option("-r,--rate", pub_rate, "Messages per second (default 1)");
  pub_cmd->add_option("-n,--count", pub_count, "Stop after N messages (default: until Ctrl-C)");
  pub_cmd->callback([] { pub(pub_topic, pub_type, pub_json, pub_rate, pub_count); });
}

const Verb topic_verb{"topic", add_topic_commands};

}  // namespace

}  // namespace tidal::cli
