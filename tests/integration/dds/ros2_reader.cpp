// A plain Cyclone DDS program for the bridge's tests, set up as ROS 2's Cyclone layer
// (rmw_cyclonedds) sets up a subscription: topic "rt/<name>", type
// "tidal_msgs::msg::dds_::<T>_" from IDL (tidal_msgs.idl, no XTypes type information), the
// rmw QoS of the profile, the type hash in USER_DATA. It knows nothing of Tidal's code.
//
//   ros2_reader read TOPIC TYPE QOS DEPTH TYPEHASH FILE   one JSON line per sample in FILE:
//       {"seq": N, "source_ns": T, "cdr_hex": "…", "value": {…}} with the bytes as received
//       (header included) and Cyclone's own decoding of them; on stdout "ready" first,
//       "matched" once a writer matched, "done received=N lost=M" after SIGINT or SIGTERM.
//       QOS: reliable, latched or stream.
//   ros2_reader discover SECONDS                       one JSON line per DDS publication seen:
//       {"topic", "type", "reliability", "durability", "history", "depth", "user_data"}
//
// CYCLONEDDS_URI and ROS_DOMAIN_ID (default 0) configure it as they configure ROS 2.
#include <dds/dds.h>
#include <dds/ddsi/ddsi_serdata.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <set>
#include <string>
#include <thread>
#include <vector>

extern "C" {
#include "tidal_msgs.h"
}

namespace {

std::atomic<bool> stop{false};

void say(const std::string& line) {
  std::printf("%s\n", line.c_str());
  std::fflush(stdout);
}

dds_entity_t participant() {
  const char* domain = std::getenv("ROS_DOMAIN_ID");
  const dds_entity_t p =
      dds_create_participant(domain ? dds_domainid_t(std::atoi(domain)) : 0, nullptr, nullptr);
  if (p < 0) {
    std::fprintf(stderr, "ros2_reader: no participant: %s\n", dds_strretcode(p));
    std::exit(1);
  }
  return p;
}

// rmw_cyclonedds' create_readwrite_qos for a KEEP_LAST profile.
dds_qos_t* subscription_qos(const std::string& kind, int depth, const std::string& typehash) {
  dds_qos_t* qos = dds_create_qos();
  dds_qset_writer_data_lifecycle(qos, false);
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, depth);
  if (kind == "stream")
    dds_qset_reliability(qos, DDS_RELIABILITY_BEST_EFFORT, 0);
  else
    dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_INFINITY);
  if (kind == "latched") {
    dds_qset_durability(qos, DDS_DURABILITY_TRANSIENT_LOCAL);
    dds_qset_durability_service(qos, 0, DDS_HISTORY_KEEP_LAST, depth, DDS_LENGTH_UNLIMITED,
                                DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
  } else {
    dds_qset_durability(qos, DDS_DURABILITY_VOLATILE);
  }
  dds_qset_liveliness(qos, DDS_LIVELINESS_AUTOMATIC, DDS_INFINITY);
  const std::string user_data = "typehash=" + typehash + ";";
  dds_qset_userdata(qos, user_data.data(), user_data.size());
  return qos;
}

nlohmann::json header(const tidal_msgs_msg_dds__Header_& h) {
  return {{"stamp_ns", h.stamp_ns}, {"seq", h.seq}};
}

nlohmann::json value_of(const tidal_msgs_msg_dds__SurrogateSample_& s) {
  return {{"header", header(s.header)}, {"volume_ml", s.volume_ml},
          {"flow_ml_s", s.flow_ml_s},   {"raw", s.raw},
          {"quality", s.quality},       {"source", s.source}};
}

nlohmann::json value_of(const tidal_msgs_msg_dds__ModelInfo_& m) {
  auto array = [](const auto& values) {
    return nlohmann::json(std::vector(std::begin(values), std::end(values)));
  };
  return {{"header", header(m.header)},        {"patient", m.patient},
          {"model_hash", m.model_hash},        {"size", array(m.size)},
          {"spacing_mm", array(m.spacing_mm)}, {"origin_mm", array(m.origin_mm)},
          {"direction", array(m.direction)},   {"volume_min_ml", m.volume_min_ml},
          {"volume_max_ml", m.volume_max_ml},  {"flow_min_ml_s", m.flow_min_ml_s},
          {"flow_max_ml_s", m.flow_max_ml_s},  {"reference_phase", m.reference_phase},
          {"phase_count", m.phase_count}};
}

template <typename T>
nlohmann::json decoded(ddsi_serdata* sample) {
  T value{};
  if (!ddsi_serdata_to_sample(sample, &value, nullptr, nullptr)) return nullptr;
  return value_of(value);
}

std::string hex(const std::vector<unsigned char>& bytes) {
  static const char digits[] = "0123456789abcdef";
  std::string text;
  for (unsigned char b : bytes) text += {digits[b >> 4], digits[b & 15]};
  return text;
}

int read(const std::string& topic_name, const std::string& type, const std::string& kind, int depth,
         const std::string& typehash, const std::string& file) {
  std::FILE* out = std::fopen(file.c_str(), "w");
  if (!out) {
    std::fprintf(stderr, "ros2_reader: cannot write %s\n", file.c_str());
    return 1;
  }
  const dds_topic_descriptor_t* descriptor = type == "SurrogateSample"
                                                 ? &tidal_msgs_msg_dds__SurrogateSample__desc
                                                 : &tidal_msgs_msg_dds__ModelInfo__desc;
  const dds_entity_t p = participant();
  const dds_entity_t topic = dds_create_topic(p, descriptor, topic_name.c_str(), nullptr, nullptr);
  dds_qos_t* qos = subscription_qos(kind, depth, typehash);
  const dds_entity_t reader = dds_create_reader(p, topic, qos, nullptr);
  dds_delete_qos(qos);
  if (topic < 0 || reader < 0) {
    std::fprintf(stderr, "ros2_reader: no reader: %s\n", dds_strretcode(reader));
    return 1;
  }
  const dds_entity_t waitset = dds_create_waitset(p);
  dds_set_status_mask(reader, DDS_DATA_AVAILABLE_STATUS | DDS_SUBSCRIPTION_MATCHED_STATUS);
  dds_waitset_attach(waitset, reader, 0);
  say("ready");
  bool matched = false;
  std::uint64_t received = 0;
  while (!stop) {
    dds_waitset_wait(waitset, nullptr, 0, DDS_MSECS(100));
    dds_subscription_matched_status_t status;
    if (!matched && dds_get_subscription_matched_status(reader, &status) == 0 &&
        status.current_count > 0) {
      matched = true;
      say("matched");
    }
    ddsi_serdata* sample = nullptr;
    dds_sample_info_t info;
    while (dds_takecdr(reader, &sample, 1, &info, DDS_ANY_STATE) == 1) {
      if (info.valid_data) {
        std::vector<unsigned char> bytes(ddsi_serdata_size(sample));
        ddsi_serdata_to_ser(sample, 0, bytes.size(), bytes.data());
        nlohmann::json value = type == "SurrogateSample"
                                   ? decoded<tidal_msgs_msg_dds__SurrogateSample_>(sample)
                                   : decoded<tidal_msgs_msg_dds__ModelInfo_>(sample);
        const nlohmann::json line = {
            {"seq", value.is_null() ? nlohmann::json(0) : value["header"]["seq"]},
            {"source_ns", info.source_timestamp},
            {"cdr_hex", hex(bytes)},
            {"value", value}};
        std::fprintf(out, "%s\n", line.dump().c_str());
        std::fflush(out);
        ++received;
      }
      ddsi_serdata_unref(sample);
    }
  }
  dds_sample_lost_status_t lost{};
  dds_get_sample_lost_status(reader, &lost);
  say("done received=" + std::to_string(received) + " lost=" + std::to_string(lost.total_count));
  dds_delete(p);
  std::fclose(out);
  return 0;
}

const char* reliability_name(const dds_qos_t* qos) {
  dds_reliability_kind_t kind;
  dds_duration_t blocking;
  if (!dds_qget_reliability(qos, &kind, &blocking)) return "best_effort";
  return kind == DDS_RELIABILITY_RELIABLE ? "reliable" : "best_effort";
}

const char* durability_name(const dds_qos_t* qos) {
  dds_durability_kind_t kind;
  if (!dds_qget_durability(qos, &kind)) return "volatile";
  switch (kind) {
    case DDS_DURABILITY_VOLATILE:
      return "volatile";
    case DDS_DURABILITY_TRANSIENT_LOCAL:
      return "transient_local";
    default:
      return "other";
  }
}

int discover(double seconds) {
  const dds_entity_t p = participant();
  const dds_entity_t reader =
      dds_create_reader(p, DDS_BUILTIN_TOPIC_DCPSPUBLICATION, nullptr, nullptr);
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  std::set<std::string> seen;
  while (!stop && std::chrono::steady_clock::now() < end) {
    void* samples[16] = {};
    dds_sample_info_t infos[16];
    const dds_return_t n = dds_take(reader, samples, infos, 16, 16);
    for (dds_return_t i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      const auto* endpoint = static_cast<const dds_builtintopic_endpoint_t*>(samples[i]);
      dds_history_kind_t history = DDS_HISTORY_KEEP_LAST;
      int32_t depth = 1;
      dds_qget_history(endpoint->qos, &history, &depth);
      void* user_data = nullptr;
      size_t user_size = 0;
      dds_qget_userdata(endpoint->qos, &user_data, &user_size);
      const nlohmann::json line = {
          {"topic", endpoint->topic_name},
          {"type", endpoint->type_name},
          {"reliability", reliability_name(endpoint->qos)},
          {"durability", durability_name(endpoint->qos)},
          {"history", history == DDS_HISTORY_KEEP_LAST ? "keep_last" : "keep_all"},
          {"depth", depth},
          {"user_data", std::string(static_cast<const char*>(user_data), user_size)}};
      dds_free(user_data);
      if (seen.insert(line.dump()).second) say(line.dump());
    }
    if (n > 0) dds_return_loan(reader, samples, n);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  dds_delete(p);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::signal(SIGINT, [](int) { stop = true; });
  std::signal(SIGTERM, [](int) { stop = true; });
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.size() == 7 && args[0] == "read")
    return read(args[1], args[2], args[3], std::atoi(args[4].c_str()), args[5], args[6]);
  if (args.size() == 2 && args[0] == "discover") return discover(std::atof(args[1].c_str()));
  std::fprintf(stderr,
               "usage: ros2_reader read TOPIC TYPE reliable|latched|stream DEPTH TYPEHASH FILE\n"
               "       ros2_reader discover SECONDS\n");
  return 2;
}
