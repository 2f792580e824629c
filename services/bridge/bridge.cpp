#include "services/bridge/bridge.hpp"

#include <dds/ddsi/ddsi_serdata.h>
#include <fmt/format.h>

#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <optional>
#include <thread>

#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/cdr.hpp"
#include "services/bridge/cdr_sertype.hpp"
#include "services/bridge/ros2_types.hpp"

namespace tidal::services::bridge {

namespace {

using namespace std::chrono_literals;

// How often an out topic looks again at who publishes it on the bus.
constexpr auto kLoopCheckEvery = 1s;

struct QosDeleter {
  void operator()(dds_qos_t* qos) const { dds_delete_qos(qos); }
};
using Qos = std::unique_ptr<dds_qos_t, QosDeleter>;

// The QoS rmw_cyclonedds gives a ROS 2 publisher or subscription of this delivery, with the
// type hash in USER_DATA as ROS 2 Jazzy announces it.
Qos endpoint_qos(const BridgedTopic& topic) {
  Qos qos(dds_create_qos());
  dds_qset_writer_data_lifecycle(qos.get(), false);  // no dispose when a writer goes
  dds_qset_history(qos.get(), DDS_HISTORY_KEEP_LAST, topic.depth);
  if (topic.delivery == Delivery::Stream)
    dds_qset_reliability(qos.get(), DDS_RELIABILITY_BEST_EFFORT, 0);
  else
    dds_qset_reliability(qos.get(), DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  if (topic.delivery == Delivery::Latched) {
    dds_qset_durability(qos.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
    dds_qset_durability_service(qos.get(), 0, DDS_HISTORY_KEEP_LAST, topic.depth,
                                DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
  } else {
    dds_qset_durability(qos.get(), DDS_DURABILITY_VOLATILE);
  }
  const dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_data_representation(qos.get(), 1, &xcdr1);
  dds_qset_ignorelocal(qos.get(), DDS_IGNORELOCAL_PARTICIPANT);  // never our own samples back
  const std::string user_data = type_hash_user_data(*topic.type);
  dds_qset_userdata(qos.get(), user_data.data(), user_data.size());
  return qos;
}

std::string cyclone_error(dds_return_t code) {
  return dds_strretcode(code);
}

dds_entity_t create_participant(const BridgeConfig& config) {
  const char* environment = std::getenv("CYCLONEDDS_URI");
  const std::string cyclone =
      cyclone_configuration(config.dds, environment ? std::string(environment) : std::string());
  if (!cyclone.empty()) {
    const dds_entity_t domain = dds_create_domain(config.dds.domain_id, cyclone.c_str());
    if (domain < 0)
      throw BridgeError(fmt::format(
          "{}: [dds] Cyclone DDS refused its configuration ({}; CYCLONEDDS_URI {}): see "
          "Cyclone's message above, and check peers, interface and cyclone_config",
          config.file.string(), cyclone_error(domain),
          environment ? fmt::format("\"{}\"", environment) : "unset"));
  }
  Qos qos(dds_create_qos());
  const std::string enclave = "enclave=/;";  // as a ROS 2 context announces itself
  dds_qset_userdata(qos.get(), enclave.data(), enclave.size());
  const dds_entity_t participant = dds_create_participant(config.dds.domain_id, qos.get(), nullptr);
  if (participant < 0)
    throw BridgeError(fmt::format("cannot join DDS domain {}: {}: check [dds] in {}",
                                  config.dds.domain_id, cyclone_error(participant),
                                  config.file.string()));
  return participant;
}

// Whether the bus publisher of `topic` is a tidal-bridge of this machine: what it publishes
// came from DDS, and writing it back out would loop.
std::optional<pid_t> bridge_publishing(const std::string& bus_topic) {
  const bus::TopicInfo info = bus::inspect_segment(bus::segment_path(bus_topic));
  if (!info.problem.empty() || !info.publisher_alive || !info.publisher_here) return std::nullopt;
  std::ifstream comm(fmt::format("/proc/{}/comm", info.publisher_pid));
  std::string name;
  std::getline(comm, name);
  if (name == "tidal-bridge") return info.publisher_pid;
  return std::nullopt;
}

// What happened to one topic's samples so far. Out: `forwarded` were written to DDS; in:
// `forwarded` were published on the bus.
struct TopicCounters {
  std::atomic<std::uint64_t> forwarded{0};
  std::atomic<std::uint64_t> failed{0};   // out: DDS refused the write; in: the CDR did not decode
  std::atomic<std::uint64_t> no_slot{0};  // in: bus readers held every slot
  std::atomic<std::uint64_t> looped{0};   // out: held back while another tidal-bridge published
                                          // the topic on the bus from DDS
};

}  // namespace

struct Bridge::Topic {
  BridgedTopic spec;
  std::string dds_name;
  dds_entity_t endpoint = 0;  // the DDS writer (out) or reader (in)
  const ddsi_sertype* type = nullptr;
  std::unique_ptr<bus::RawSubscriber> subscriber;  // out
  std::unique_ptr<bus::RawPublisher> publisher;    // in
  std::mutex publishing;  // in: hands the publisher from one Cyclone thread to the next
  TopicCounters counters;
  std::uint32_t matched = 0;  // DDS readers (out) or writers (in) last reported
  std::thread thread;         // out
};

Bridge::Bridge(const BridgeConfig& config) : config_(config) {
  participant_ = create_participant(config_);
  try {
    for (const BridgedTopic& spec : config_.topics) {
      auto topic = std::make_unique<Topic>();
      topic->spec = spec;
      topic->dds_name = dds_topic_name(spec.topic);
      const CdrTopic dds_topic =
          create_cdr_topic(participant_, topic->dds_name, dds_type_name(*spec.type), nullptr);
      if (dds_topic.topic < 0)
        throw BridgeError(fmt::format("{}: cannot create DDS topic {}: {}", spec.topic,
                                      topic->dds_name, cyclone_error(dds_topic.topic)));
      topic->type = dds_topic.type;
      const Qos qos = endpoint_qos(spec);
      if (spec.direction == Direction::Out) {
        topic->endpoint = dds_create_writer(participant_, dds_topic.topic, qos.get(), nullptr);
        topic->subscriber = std::make_unique<bus::RawSubscriber>(spec.topic, spec.type);
      } else {
        // Samples go onto the bus in Cyclone's thread that delivers them: no wake-up between.
        topic->publisher = std::make_unique<bus::RawPublisher>(spec.topic, *spec.type);
        dds_listener_t* listener = dds_create_listener(topic.get());
        dds_lset_data_available(listener, [](dds_entity_t, void* arg) {
          Topic& in = *static_cast<Topic*>(arg);
          const std::lock_guard lock(in.publishing);
          take_in(in);
        });
        topic->endpoint = dds_create_reader(participant_, dds_topic.topic, qos.get(), listener);
        dds_delete_listener(listener);
      }
      if (topic->endpoint < 0)
        throw BridgeError(fmt::format("{}: cannot create the DDS {} of {}: {}", spec.topic,
                                      spec.direction == Direction::Out ? "writer" : "reader",
                                      topic->dds_name, cyclone_error(topic->endpoint)));
      topics_.push_back(std::move(topic));
    }
  } catch (...) {
    dds_delete(participant_);
    throw;
  }
}

Bridge::~Bridge() {
  for (auto& topic : topics_)
    if (topic->thread.joinable()) topic->thread.join();
  dds_delete(participant_);  // and every reader, writer and topic with it
}

void Bridge::forward_out(Topic& topic, const std::atomic<bool>& stop,
                         std::chrono::nanoseconds wake) {
  bus::RawSubscriber& bus = *topic.subscriber;
  const msg::Descriptor& type = *topic.spec.type;
  bool reported_bus = false, reported_write = false;
  std::optional<pid_t> looping;
  auto next_loop_check = std::chrono::steady_clock::now();
  while (!stop.load(std::memory_order_relaxed)) {
    if (bus.wait(wake) == bus::WaitResult::Error) {
      if (!std::exchange(reported_bus, true))
        fmt::print(stderr, "tidal-bridge: out {}: {}\n", topic.spec.topic, bus.error());
      std::this_thread::sleep_for(wake);
      continue;
    }
    reported_bus = false;
    if (std::chrono::steady_clock::now() >= next_loop_check) {
      const std::optional<pid_t> bridge = bridge_publishing(bus.topic());
      if (bridge && !looping)
        fmt::print(stderr,
                   "tidal-bridge: out {}: not bridged while tidal-bridge (process {}) publishes "
                   "it on this bus from DDS: it would go round in a loop\n",
                   topic.spec.topic, *bridge);
      looping = bridge;
      next_loop_check = std::chrono::steady_clock::now() + kLoopCheckEvery;
    }
    while (bus::RawSample sample = bus.next()) {
      if (looping) {
        topic.counters.looped.fetch_add(1, std::memory_order_relaxed);
        continue;
      }
      ddsi_serdata* cdr = make_cdr_sample(topic.type, msg::cdr_size(type, sample.data()));
      msg::encode_cdr(type, sample.data(), cdr_bytes(cdr));
      cdr->timestamp.v = static_cast<int64_t>(sample.publish_ns());  // the bus's publish time
      cdr->statusinfo = 0;
      if (const dds_return_t rc = dds_forwardcdr(topic.endpoint, cdr); rc < 0) {
        topic.counters.failed.fetch_add(1, std::memory_order_relaxed);
        if (!std::exchange(reported_write, true))
          fmt::print(stderr, "tidal-bridge: out {}: DDS refused a sample: {}\n", topic.spec.topic,
                     cyclone_error(rc));
      } else {
        topic.counters.forwarded.fetch_add(1, std::memory_order_relaxed);
      }
    }
  }
}

void Bridge::take_in(Topic& topic) {  // static: Cyclone's listener calls it
  ddsi_serdata* taken = nullptr;
  dds_sample_info_t info;
  while (dds_takecdr(topic.endpoint, &taken, 1, &info, DDS_ANY_STATE) == 1) {
    if (info.valid_data) {
      bus::RawLoan loan = topic.publisher->loan();
      if (!loan) {
        topic.counters.no_slot.fetch_add(1, std::memory_order_relaxed);
      } else if (const std::optional<std::string> problem =
                     msg::decode_cdr(*topic.spec.type, cdr_bytes(taken), loan.data())) {
        if (topic.counters.failed.fetch_add(1, std::memory_order_relaxed) == 0)
          fmt::print(stderr, "tidal-bridge: in {}: a sample from DDS is not a {}: {}\n",
                     topic.dds_name, topic.spec.type->name, *problem);
      } else {
        topic.publisher->publish(std::move(loan));
        topic.counters.forwarded.fetch_add(1, std::memory_order_relaxed);
      }
    }
    ddsi_serdata_unref(taken);
  }
}

void Bridge::report_matches(Topic& topic) {
  std::uint32_t matched = 0;
  if (topic.spec.direction == Direction::Out) {
    dds_publication_matched_status_t status{};
    if (dds_get_publication_matched_status(topic.endpoint, &status) != DDS_RETCODE_OK) return;
    matched = status.current_count;
  } else {
    dds_subscription_matched_status_t status{};
    if (dds_get_subscription_matched_status(topic.endpoint, &status) != DDS_RETCODE_OK) return;
    matched = status.current_count;
  }
  if (matched == topic.matched) return;
  topic.matched = matched;
  const bool out = topic.spec.direction == Direction::Out;
  fmt::print("tidal-bridge: {} {}: {} DDS {}{}\n", out ? "out" : "in", topic.spec.topic, matched,
             out ? "reader" : "writer", matched == 1 ? "" : "s");
  std::fflush(stdout);
}

void Bridge::run(const std::atomic<bool>& stop, std::chrono::nanoseconds wake_every) {
  // Readers and writers wake this thread when peers match or go, which it reports.
  const dds_entity_t waitset = dds_create_waitset(participant_);
  for (std::size_t i = 0; i < topics_.size(); ++i) {
    Topic& topic = *topics_[i];
    if (topic.spec.direction == Direction::Out) {
      dds_set_status_mask(topic.endpoint, DDS_PUBLICATION_MATCHED_STATUS);
      topic.thread =
          std::thread([this, &stop, wake_every, &topic] { forward_out(topic, stop, wake_every); });
    } else {
      dds_set_status_mask(topic.endpoint, DDS_SUBSCRIPTION_MATCHED_STATUS);
    }
    dds_waitset_attach(waitset, topic.endpoint, static_cast<dds_attach_t>(i));
    report_matches(topic);
  }
  std::vector<dds_attach_t> triggered(topics_.size());
  while (!stop.load(std::memory_order_relaxed)) {
    const dds_return_t n =
        dds_waitset_wait(waitset, triggered.data(), triggered.size(), wake_every.count());
    for (dds_return_t i = 0; i < n && std::size_t(i) < triggered.size(); ++i) {
      Topic& topic = *topics_.at(std::size_t(triggered[std::size_t(i)]));
      report_matches(topic);
    }
  }
  for (auto& topic : topics_)
    if (topic->thread.joinable()) topic->thread.join();
  dds_delete(waitset);
}

std::vector<std::string> Bridge::summary() const {
  std::vector<std::string> lines;
  for (const auto& topic : topics_) {
    const TopicCounters& c = topic->counters;
    if (topic->spec.direction == Direction::Out) {
      lines.push_back(fmt::format(
          "out {} → {}: {} written to DDS, {} refused by DDS, {} missed on the bus, {} not "
          "bridged back (loop)",
          topic->spec.topic, topic->dds_name, c.forwarded.load(), c.failed.load(),
          topic->subscriber->missed(), c.looped.load()));
    } else {
      dds_sample_lost_status_t lost{};
      dds_get_sample_lost_status(topic->endpoint, &lost);
      lines.push_back(fmt::format(
          "in {} → {}: {} published on the bus, {} lost on DDS, {} not decoded, {} without a "
          "free slot",
          topic->dds_name, topic->spec.topic, c.forwarded.load(), lost.total_count, c.failed.load(),
          c.no_slot.load()));
    }
  }
  return lines;
}

}  // namespace tidal::services::bridge
