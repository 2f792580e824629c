// bridge_bench: a surrogate sample from one host's bus to the other's through two tidal-bridges
// (bus A → bridge A → DDS → bridge B → bus B), beside a plain Cyclone DDS writer on host A and
// reader on host B with the same bytes and QoS, in the same run; and each half alone (bus A →
// bridge A → plain reader B; plain writer A → bridge B → bus B) to show where time goes. Hosts
// are network namespaces joined by a veth pair, as in the bridge's tests (root only; elsewhere
// both "hosts" share the loopback interface, and the rows say so).
//
// Latency is one-way: CLOCK_MONOTONIC at the writer's publish (in the sample's stamp_ns) to the
// reader's wake-up, one clock for every namespace. Samples go at 100 Hz, one at a time; the
// paths take turns in rounds so that the machine's other load falls on all alike.
//
// With --scheduling fifo every process of the run (the bridges, the plain programs, this one)
// runs at SCHED_FIFO 50, as a station's real-time parts would, so that other work on the
// machine does not stand between a wake-up and its thread.
//
//   bridge_bench [--rounds 4] [--samples 250] [--scheduling normal|fifo] [--json] [--quick]
#include <fmt/format.h>
#include <sched.h>
#include <sys/prctl.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <dds/dds.h>
#include <dds/ddsi/ddsi_serdata.h>

#include "base/clock.hpp"
#include "base/percentile.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/cdr.hpp"
#include "msg/surrogate_sample.hpp"
#include "services/bridge/cdr_sertype.hpp"
#include "services/bridge/ros2_types.hpp"
#include "support/child_process.hpp"

namespace {

using namespace std::chrono_literals;
using tidal::monotonic_ns;
using tidal::msg::SurrogateSample;
using tidal::testing::ChildProcess;
namespace bridge = tidal::services::bridge;
using Publisher = tidal::bus::Publisher<SurrogateSample>;
using Subscriber = tidal::bus::Subscriber<SurrogateSample>;

constexpr int kWarmUp = 10;  // first samples of a round (ARP, first sends) are not counted
constexpr auto kInterval = 10ms;
constexpr auto kPatience = 10s;  // for one sample

// DDS topics, each with one writer and one reader (a second reader would cost its writer a
// second packet): the plain pair's; bridge A's to bridge B; bridge A's to the plain reader;
// the plain writer's to bridge B.
const std::string kPlain = "rt/bench/plain";
const std::string kOutOfBridge = "rt/bench/out";
const std::string kIntoBridge = "rt/bench/in";

struct Host {
  std::string ns;  // empty: the root namespace, over lo
  std::string link;
  std::string address;
  std::string domain;
};

std::string self_path() {
  return std::filesystem::read_symlink("/proc/self/exe").string();
}

bool run_quietly(const std::vector<std::string>& argv) {
  return tidal::testing::run(argv, 30s).exit_code == 0;
}

// Two namespaces joined by veth; false when namespaces are not permitted here.
bool make_hosts(Host& a, Host& b) {
  const std::string ip = "/usr/sbin/ip";
  if (::geteuid() != 0 || ::access(ip.c_str(), X_OK) != 0) return false;
  if (!run_quietly({ip, "netns", "add", a.ns})) return false;
  return run_quietly({ip, "netns", "add", b.ns}) &&
         run_quietly({ip, "link", "add", a.link, "netns", a.ns, "type", "veth", "peer", "name",
                      b.link, "netns", b.ns}) &&
         run_quietly({ip, "-n", a.ns, "addr", "add", a.address + "/24", "dev", a.link}) &&
         run_quietly({ip, "-n", b.ns, "addr", "add", b.address + "/24", "dev", b.link}) &&
         run_quietly({ip, "-n", a.ns, "link", "set", a.link, "up"}) &&
         run_quietly({ip, "-n", b.ns, "link", "set", b.link, "up"}) &&
         // Cyclone wakes its receive threads through lo when it shuts down.
         run_quietly({ip, "-n", a.ns, "link", "set", "lo", "up"}) &&
         run_quietly({ip, "-n", b.ns, "link", "set", "lo", "up"});
}

void remove_hosts(const Host& a, const Host& b) {
  for (const Host* host : {&a, &b})
    if (!host->ns.empty()) run_quietly({"/usr/sbin/ip", "netns", "del", host->ns});
}

std::string cyclone_xml(const Host& host, const Host& other) {
  return fmt::format(
      "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface name=\"{}\"/>"
      "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
      "<ParticipantIndex>auto</ParticipantIndex><Peers><Peer address=\"{}\"/></Peers>"
      "</Discovery></Domain></CycloneDDS>",
      host.link, other.address);
}

std::unique_ptr<ChildProcess> start(const Host& host, const Host& other,
                                    std::vector<std::string> command) {
  std::vector<std::string> argv;
  if (!host.ns.empty()) argv = {"/usr/sbin/ip", "netns", "exec", host.ns};
  argv.insert(argv.end(), {"/usr/bin/env", "TIDAL_DOMAIN=" + host.domain,
                           "CYCLONEDDS_URI=" + cyclone_xml(host, other)});
  argv.insert(argv.end(), command.begin(), command.end());
  return std::make_unique<ChildProcess>(argv, ChildProcess::Stderr::IntoStdout);
}

// Reads lines until one starting with each of `prefixes` came, in any order.
bool wait_for(ChildProcess& child, std::vector<std::string> prefixes) {
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (!prefixes.empty() && std::chrono::steady_clock::now() < deadline)
    if (auto line = child.read_line(1s))
      std::erase_if(prefixes, [&](const std::string& prefix) { return line->starts_with(prefix); });
  return prefixes.empty();
}

// A bus endpoint of `host`'s domain, made in this process.
template <typename Endpoint>
std::unique_ptr<Endpoint> on_bus(const Host& host, const std::string& topic) {
  ::setenv("TIDAL_DOMAIN", host.domain.c_str(), 1);
  auto endpoint = std::make_unique<Endpoint>(topic);
  ::unsetenv("TIDAL_DOMAIN");
  return endpoint;
}

// The plain programs' QoS: the bridge's for SurrogateSample (reliable, keep last 50, volatile).
dds_qos_t* plain_qos() {
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, 50);
  dds_qset_durability(qos, DDS_DURABILITY_VOLATILE);
  const dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_data_representation(qos, 1, &xcdr1);
  return qos;
}

bridge::CdrTopic raw_topic(dds_entity_t participant, const std::string& name) {
  return bridge::create_cdr_topic(participant, name,
                                  bridge::dds_type_name(SurrogateSample::descriptor()), nullptr);
}

// --role writer TOPIC N: once a reader matched, N SurrogateSamples at 100 Hz, stamped at the
// write.
int plain_writer(const std::string& name, int count) {
  const dds_entity_t participant = dds_create_participant(DDS_DOMAIN_DEFAULT, nullptr, nullptr);
  const bridge::CdrTopic topic = raw_topic(participant, name);
  dds_qos_t* qos = plain_qos();
  const dds_entity_t writer = dds_create_writer(participant, topic.topic, qos, nullptr);
  dds_delete_qos(qos);
  dds_publication_matched_status_t matched{};
  for (int i = 0; i < 3000 && matched.current_count == 0; ++i) {
    dds_get_publication_matched_status(writer, &matched);
    std::this_thread::sleep_for(10ms);
  }
  SurrogateSample sample;
  sample.source = "bench";
  for (int i = 1; i <= count; ++i) {
    std::this_thread::sleep_for(kInterval);
    sample.header.seq = std::uint64_t(i);
    sample.header.stamp_ns = monotonic_ns();
    const std::vector<std::byte> cdr = tidal::msg::encode_cdr(sample);
    ddsi_serdata* data = bridge::make_cdr_sample(topic.type, cdr.size());
    std::copy(cdr.begin(), cdr.end(), bridge::cdr_bytes(data).begin());
    dds_writecdr(writer, data);
  }
  std::this_thread::sleep_for(500ms);  // acknowledgements
  dds_delete(participant);
  return 0;
}

std::atomic<bool> stop{false};

// --role reader TOPIC: prints "ready", then "latency_ns N" per sample, until SIGTERM.
int plain_reader(const std::string& name) {
  std::signal(SIGTERM, [](int) { stop = true; });
  const dds_entity_t participant = dds_create_participant(DDS_DOMAIN_DEFAULT, nullptr, nullptr);
  const bridge::CdrTopic topic = raw_topic(participant, name);
  dds_qos_t* qos = plain_qos();
  const dds_entity_t reader = dds_create_reader(participant, topic.topic, qos, nullptr);
  dds_delete_qos(qos);
  const dds_entity_t waitset = dds_create_waitset(participant);
  dds_set_status_mask(reader, DDS_DATA_AVAILABLE_STATUS);
  dds_waitset_attach(waitset, reader, 0);
  std::printf("ready\n");
  std::fflush(stdout);
  SurrogateSample sample;
  while (!stop) {
    dds_waitset_wait(waitset, nullptr, 0, DDS_MSECS(100));
    ddsi_serdata* taken = nullptr;
    dds_sample_info_t info;
    while (dds_takecdr(reader, &taken, 1, &info, DDS_ANY_STATE) == 1) {
      const std::uint64_t now = monotonic_ns();
      if (info.valid_data && !tidal::msg::decode_cdr(bridge::cdr_bytes(taken), sample)) {
        std::printf("latency_ns %llu\n",
                    static_cast<unsigned long long>(now - sample.header.stamp_ns));
        std::fflush(stdout);
      }
      ddsi_serdata_unref(taken);
    }
  }
  dds_delete(participant);
  return 0;
}

// The next latency (µs) a plain reader prints.
std::optional<double> reader_latency(ChildProcess& reader) {
  const std::optional<std::string> line = reader.read_line(kPatience);
  if (!line || !line->starts_with("latency_ns ")) return std::nullopt;
  return std::stod(line->substr(11)) / 1e3;
}

// The latency (µs) of the next sample on a bus subscriber.
std::optional<double> bus_latency(Subscriber& in) {
  const auto deadline = std::chrono::steady_clock::now() + kPatience;
  while (std::chrono::steady_clock::now() < deadline) {
    if (auto got = in.next()) return double(monotonic_ns() - got->header.stamp_ns) / 1e3;
    in.wait(100ms);
  }
  return std::nullopt;
}

// One round's latencies (µs) of each path.
struct Round {
  std::vector<double> cyclone, bridge_out, bridge_in, bridges;
};

void drop_warm_up(std::vector<double>& latencies) {
  latencies.erase(latencies.begin(),
                  latencies.begin() + std::min<std::ptrdiff_t>(kWarmUp, std::ssize(latencies)));
}

// A plain writer on host A to `topic` for `count` samples, each read with `take`.
template <typename Take>
bool from_plain_writer(const Host& a, const Host& b, const std::string& topic, int count, Take take,
                       std::vector<double>& out) {
  const auto writer = start(a, b, {self_path(), "--role", "writer", topic, std::to_string(count)});
  for (int i = 0; i < count; ++i) {
    const std::optional<double> latency = take();
    if (!latency) return false;
    out.push_back(*latency);
  }
  drop_warm_up(out);
  return writer->wait() == 0;
}

// Published on host A's bus, taken with `take` on host B.
template <typename Take>
bool from_bus(Publisher& out, int count, std::uint64_t& seq, Take take, std::vector<double>& into) {
  SurrogateSample sample;
  sample.source = "bench";
  for (int i = 0; i < count; ++i) {
    std::this_thread::sleep_for(kInterval);
    sample.header.seq = ++seq;
    sample.header.stamp_ns = monotonic_ns();
    if (out.publish(sample) == 0) return false;
    const std::optional<double> latency = take();
    if (!latency) return false;
    into.push_back(*latency);
  }
  drop_warm_up(into);
  return true;
}

struct Row {
  std::string path, label;
  std::vector<double> latencies_us;
};

void print(const std::vector<Row>& rows, const std::string& hosts, const std::string& scheduling,
           bool json) {
  for (const Row& row : rows) {
    const double p50 = tidal::percentile(row.latencies_us, 0.5);
    const double p99 = tidal::percentile(row.latencies_us, 0.99);
    const double max = tidal::percentile(row.latencies_us, 1.0);
    if (json)
      fmt::print(
          "{{\"path\": \"{}\", \"hosts\": \"{}\", \"scheduling\": \"{}\", \"samples\": {}, "
          "\"p50_us\": {:.1f}, \"p99_us\": {:.1f}, \"max_us\": {:.1f}}}\n",
          row.path, hosts, scheduling, row.latencies_us.size(), p50, p99, max);
    else
      fmt::print("{:<40} {:>8} {:>9.1f} {:>9.1f} {:>9.1f}\n", row.label, row.latencies_us.size(),
                 p50, p99, max);
  }
  if (json) return;
  const auto added = [&](double q) {
    return (tidal::percentile(rows[3].latencies_us, q) /
                tidal::percentile(rows[0].latencies_us, q) -
            1) *
           100;
  };
  fmt::print("the bridges add {:+.0f} % at p50 and {:+.0f} % at p99 to Cyclone's own path\n",
             added(0.5), added(0.99));
}

struct Options {
  int rounds = 4;
  int samples = 250;
  bool fifo = false;
  bool json = false;
};

// With the bridges and plain readers running: the rounds, each path in turn.
std::optional<std::vector<Row>> rounds(const Options& options, const Host& a, const Host& b,
                                       ChildProcess& plain_reader, ChildProcess& bridged_reader) {
  auto to_bridge = on_bus<Publisher>(a, "/bench/surrogate");
  auto to_reader = on_bus<Publisher>(a, "/bench/out");
  auto from_bridge = on_bus<Subscriber>(b, "/bench/surrogate");
  auto into_bus = on_bus<Subscriber>(b, "/bench/in");
  std::vector<Row> rows = {{"cyclone", "Cyclone writer A → reader B", {}},
                           {"bridge_out", "bus A → bridge A → DDS → reader B", {}},
                           {"bridge_in", "writer A → DDS → bridge B → bus B", {}},
                           {"bridges", "bus A → bridge A → DDS → bridge B → bus B", {}}};
  std::uint64_t seq = 0;
  for (int r = 0; r < options.rounds; ++r) {
    Round round;
    const auto plain = [&] { return reader_latency(plain_reader); };
    const auto bridged = [&] { return reader_latency(bridged_reader); };
    const auto bus_b = [&] { return bus_latency(*from_bridge); };
    const auto into_bus_b = [&] { return bus_latency(*into_bus); };
    if (!from_plain_writer(a, b, kPlain, options.samples, plain, round.cyclone) ||
        !from_bus(*to_reader, options.samples, seq, bridged, round.bridge_out) ||
        !from_plain_writer(a, b, kIntoBridge, options.samples, into_bus_b, round.bridge_in) ||
        !from_bus(*to_bridge, options.samples, seq, bus_b, round.bridges))
      return std::nullopt;
    for (auto [row, latencies] : {std::pair{&rows[0], &round.cyclone},
                                  {&rows[1], &round.bridge_out},
                                  {&rows[2], &round.bridge_in},
                                  {&rows[3], &round.bridges}})
      row->latencies_us.insert(row->latencies_us.end(), latencies->begin(), latencies->end());
  }
  return rows;
}

int measure(const Options& options) {
  if (options.fifo) {  // inherited by every thread and process started from here on
    const sched_param priority{.sched_priority = 50};
    if (::sched_setscheduler(0, SCHED_FIFO, &priority) != 0) {
      fmt::print(stderr, "bridge_bench: --scheduling fifo: SCHED_FIFO is not permitted here\n");
      return 1;
    }
  }
  Host a{fmt::format("tidal-bench-{}-a", ::getpid()), "veth-a", "10.16.0.1",
         fmt::format("bridge-bench-{}-a", ::getpid())};
  Host b{fmt::format("tidal-bench-{}-b", ::getpid()), "veth-b", "10.16.0.2",
         fmt::format("bridge-bench-{}-b", ::getpid())};
  const bool namespaces = make_hosts(a, b);
  if (!namespaces) {
    remove_hosts(a, b);
    a.ns = b.ns = "";
    a.link = b.link = "lo";
    a.address = b.address = "127.0.0.1";
  }
  const std::filesystem::path folder =
      std::filesystem::temp_directory_path() / fmt::format("tidal-bridge-bench-{}", ::getpid());
  std::filesystem::create_directories(folder);
  const std::string surrogate = "topic = \"/bench/surrogate\"\ntype = \"SurrogateSample\"\n";
  std::ofstream(folder / "a.toml")
      << "[[out]]\n"
      << surrogate << "[[out]]\ntopic = \"/bench/out\"\ntype = \"SurrogateSample\"\n";
  std::ofstream(folder / "b.toml")
      << "[[in]]\n"
      << surrogate << "[[in]]\ntopic = \"/bench/in\"\ntype = \"SurrogateSample\"\n";
  int status = 1;
  {
    const auto bridge_b = start(b, a, {TIDAL_BRIDGE_EXE, "--config", (folder / "b.toml").string()});
    const auto bridge_a = start(a, b, {TIDAL_BRIDGE_EXE, "--config", (folder / "a.toml").string()});
    const auto plain_reader = start(b, a, {self_path(), "--role", "reader", kPlain});
    const auto bridged_reader = start(b, a, {self_path(), "--role", "reader", kOutOfBridge});
    std::optional<std::vector<Row>> rows;
    if (wait_for(*bridge_a, {"tidal-bridge: out /bench/surrogate: 1 DDS reader",
                             "tidal-bridge: out /bench/out: 1 DDS reader"}) &&
        wait_for(*plain_reader, {"ready"}) && wait_for(*bridged_reader, {"ready"}))
      rows = rounds(options, a, b, *plain_reader, *bridged_reader);
    else
      fmt::print(stderr, "bridge_bench: the bridges or the plain readers did not start or match\n");
    if (rows) {
      if (!options.json)
        fmt::print(
            "bridge_bench: {} rounds of {} samples at 100 Hz, one at a time; hosts: {}; {} "
            "scheduling\n{:<40} {:>8} {:>9} {:>9} {:>9}\n",
            options.rounds, options.samples,
            namespaces ? "two network namespaces joined by veth" : "loopback, one namespace",
            options.fifo ? "SCHED_FIFO 50" : "normal", "path", "samples", "p50_us", "p99_us",
            "max_us");
      print(*rows, namespaces ? "namespaces" : "loopback", options.fifo ? "fifo" : "normal",
            options.json);
      status = 0;
    } else {
      fmt::print(stderr, "bridge_bench: a sample did not arrive within {} s\n", kPatience.count());
    }
    for (ChildProcess* child : {bridge_a.get(), bridge_b.get()}) child->signal(SIGINT);
    for (ChildProcess* child : {plain_reader.get(), bridged_reader.get()}) child->signal(SIGTERM);
    for (ChildProcess* child :
         {bridge_a.get(), bridge_b.get(), plain_reader.get(), bridged_reader.get()})
      child->wait();
  }
  remove_hosts(a, b);
  std::filesystem::remove_all(folder);
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.size() >= 2 && args[0] == "--role") ::prctl(PR_SET_PDEATHSIG, SIGTERM);  // no orphans
  if (args.size() == 3 && args[0] == "--role" && args[1] == "reader") return plain_reader(args[2]);
  if (args.size() == 4 && args[0] == "--role" && args[1] == "writer")
    return plain_writer(args[2], std::stoi(args[3]));
  Options options;
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--json") {
      options.json = true;
    } else if (args[i] == "--quick") {
      options.rounds = 1;
      options.samples = 40;
    } else if (args[i] == "--scheduling" && i + 1 < args.size() &&
               (args[i + 1] == "normal" || args[i + 1] == "fifo")) {
      options.fifo = args[++i] == "fifo";
    } else if ((args[i] == "--rounds" || args[i] == "--samples") && i + 1 < args.size()) {
      const int value = std::atoi(args[++i].c_str());
      if (value <= (args[i - 1] == "--samples" ? kWarmUp : 0) || value > 100'000) {
        fmt::print(stderr, "bridge_bench: {} is {}: give {} … 100000\n", args[i - 1], args[i],
                   args[i - 1] == "--samples" ? kWarmUp + 1 : 1);
        return 2;
      }
      (args[i - 1] == "--rounds" ? options.rounds : options.samples) = value;
    } else {
      fmt::print(stderr,
                 "usage: bridge_bench [--rounds 4] [--samples 250] [--scheduling normal|fifo] "
                 "[--json] [--quick]\n");
      return 2;
    }
  }
  return measure(options);
}
