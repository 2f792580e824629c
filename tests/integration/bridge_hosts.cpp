// tidal-bridge across hosts (issue 15). Two network namespaces joined by a veth pair stand for
// two PCs (no uplink, unicast discovery through Cyclone's Peers), each with a bus of its own
// (its own TIDAL_DOMAIN): host A has the spirometer (tidal-spirometry, sim) and the bridge out;
// host B the bridge in, its own tidal-model, and a plain Cyclone DDS reader set up as ROS 2
// sets one up (dds/ros2_reader.cpp). What the test checks comes from the logs `tidal record`
// writes on each host and from what the plain reader took.
//
// The long run lasts TIDAL_BRIDGE_RUN_S seconds (default 10; the 60 s run:
// TIDAL_BRIDGE_RUN_S=60 build/tests/bridge_host_tests --gtest_filter='*EverySurrogate*').
// Needs root for `ip netns`; skipped, saying why, where namespaces are not permitted.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "log/reader.hpp"
#include "msg/cdr.hpp"
#include "msg/model_info.hpp"
#include "msg/motion_field_digest.hpp"
#include "msg/needle_state.hpp"
#include "msg/surrogate_sample.hpp"
#include "services/bridge/ros2_types.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"
#include "support/known_model.hpp"
#include "volume/patient.hpp"

namespace tidal {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using services::bridge::type_hash;
using testing::ChildProcess;

// A process started in a host's namespace, its output (stdout and stderr) kept as it is read.
struct Process {
  std::string name;
  std::unique_ptr<ChildProcess> child;
  std::string said;

  // Reads lines until one starts with `prefix`; false if none came within `timeout`.
  bool wait_for(const std::string& prefix, std::chrono::milliseconds timeout = 30s) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      const std::optional<std::string> line = child->read_line(std::max(left, 1ms));
      if (!line) return false;
      said += *line + "\n";
      if (line->starts_with(prefix)) return true;
    }
    return false;
  }
  // SIGINT, then everything it says until it ends; its exit code.
  int stop() {
    child->signal(SIGINT);
    said += child->read_all(30s);
    return child->wait();
  }
  // The number just before `words` in the first line of its output that starts with
  // `line_start`: 512 for "written to DDS" in "tidal-bridge: stopped: out …: 512 written to DDS".
  std::optional<std::uint64_t> number_before(const std::string& words,
                                             const std::string& line_start) const {
    std::istringstream lines(said);
    std::string line;
    while (std::getline(lines, line)) {
      if (!line.starts_with(line_start)) continue;
      std::smatch match;
      if (std::regex_search(line, match, std::regex("(\\d+) " + words)))
        return std::stoull(match[1]);
    }
    return std::nullopt;
  }
};

// One "PC": a network namespace holding one end of the veth pair, and a bus domain.
struct Host {
  std::string ns;
  std::string link;
  std::string address;
  std::string domain;
};

std::string find_ip() {
  for (const char* path : {"/usr/sbin/ip", "/sbin/ip", "/usr/bin/ip", "/bin/ip"})
    if (::access(path, X_OK) == 0) return path;
  return {};
}

std::string hex(std::span<const std::byte> bytes) {
  std::string text;
  for (const std::byte b : bytes) text += fmt::format("{:02x}", std::to_integer<int>(b));
  return text;
}

// The bytes a DDS reader gets for `cdr`: the same, and RTPS's padding to a multiple of 4.
bool same_bytes_padded(const std::string& received_hex, std::span<const std::byte> cdr) {
  const std::string sent = hex(cdr);
  if (!received_hex.starts_with(sent) || received_hex.size() - sent.size() > 6) return false;
  return received_hex.find_first_not_of('0', sent.size()) == std::string::npos;
}

struct Logged {
  std::uint64_t seq = 0;
  std::uint64_t log_time_ns = 0;
  std::vector<std::byte> cdr;
};

// The messages of `topic` in a log with their header.seq, in log-time order.
template <typename T>
std::vector<Logged> logged(const std::filesystem::path& file, const std::string& topic) {
  log::Reader reader(file);
  std::vector<Logged> out;
  auto cursor = reader.messages({.topics = {topic}});
  while (auto view = cursor.next()) {
    T message;
    EXPECT_EQ(msg::decode_cdr(view->message.data, message), std::nullopt) << topic;
    out.push_back({message.header.seq,
                   view->message.log_time_ns,
                   {view->message.data.begin(), view->message.data.end()}});
  }
  return out;
}

std::map<std::uint64_t, msg::MotionFieldDigest> digests(const std::filesystem::path& file) {
  log::Reader reader(file);
  std::map<std::uint64_t, msg::MotionFieldDigest> by_seq;
  auto cursor = reader.messages({.topics = {"/model/field/digest"}});
  while (auto view = cursor.next()) {
    msg::MotionFieldDigest digest;
    EXPECT_EQ(msg::decode_cdr(view->message.data, digest), std::nullopt);
    by_seq[digest.surrogate_seq] = digest;
  }
  return by_seq;
}

// Equal fields: everything the model computed (header.seq counts each service's own fields).
bool same_field(const msg::MotionFieldDigest& a, const msg::MotionFieldDigest& b) {
  return a.header.stamp_ns == b.header.stamp_ns && a.surrogate_seq == b.surrogate_seq &&
         a.model_hash == b.model_hash && a.volume_ml == b.volume_ml && a.flow_ml_s == b.flow_ml_s &&
         a.flags == b.flags && a.size == b.size && a.spacing_mm == b.spacing_mm &&
         a.origin_mm == b.origin_mm && a.direction == b.direction &&
         a.displacement_count == b.displacement_count && a.displacement_xxh3 == b.displacement_xxh3;
}

std::vector<nlohmann::json> json_lines(const std::filesystem::path& file) {
  std::vector<nlohmann::json> lines;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty()) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

class TwoHosts : public ::testing::Test {
 protected:
  void SetUp() override {
    ip_ = find_ip();
    if (::geteuid() != 0 || ip_.empty())
      GTEST_SKIP() << "needs root and iproute2's ip for network namespaces: run as root";
    static int counter = 0;
    const std::string prefix = fmt::format("tidal-bridge-{}-{}", ::getpid(), counter++);
    a_ = {prefix + "-a", "veth-a", "10.15.0.1", fmt::format("tb{}-{}-a", ::getpid(), counter)};
    b_ = {prefix + "-b", "veth-b", "10.15.0.2", fmt::format("tb{}-{}-b", ::getpid(), counter)};
    const testing::Result made = testing::run({ip_, "netns", "add", a_.ns});
    if (made.exit_code != 0)
      GTEST_SKIP() << "network namespaces are not permitted here (ip netns add: " << made.output
                   << ")";
    ip({"netns", "add", b_.ns});
    ip({"link", "add", a_.link, "netns", a_.ns, "type", "veth", "peer", "name", b_.link, "netns",
        b_.ns});
    for (const Host* host : {&a_, &b_}) {
      ip({"-n", host->ns, "addr", "add", host->address + "/24", "dev", host->link});
      ip({"-n", host->ns, "link", "set", host->link, "up"});
      ip({"-n", host->ns, "link", "set", "lo", "up"});
    }
    folder_ = std::filesystem::temp_directory_path() / prefix;
    std::filesystem::remove_all(folder_);
    std::filesystem::create_directories(folder_);
  }

  void TearDown() override {
    processes_.clear();  // kills what is left
    if (ip_.empty() || a_.ns.empty()) return;
    for (const Host* host : {&a_, &b_}) {
      testing::run({ip_, "netns", "del", host->ns});
      const std::vector<std::string> left = testing::files_of_domain(host->domain);
      if (!HasFailure()) {
        EXPECT_TRUE(left.empty()) << "segments left in /dev/shm";
      }
      for (const std::string& name : left)
        std::filesystem::remove(std::filesystem::path("/dev/shm") / name);
    }
    if (!HasFailure()) std::filesystem::remove_all(folder_);
  }

  void ip(std::vector<std::string> args) {
    args.insert(args.begin(), ip_);
    const testing::Result result = testing::run(args);
    ASSERT_EQ(result.exit_code, 0)
        << fmt::format("{}", fmt::join(args, " ")) << ": " << result.output;
  }

  std::string path(const std::string& name) const { return (folder_ / name).string(); }
  void write(const std::string& name, const std::string& text) const {
    std::ofstream(folder_ / name) << text;
  }

  void write_patient() const {
    volume::Geometry g;
    g.size = {16, 16, 16};
    g.spacing_mm = {2.0, 2.5, 3.0};
    volume::PatientPackage patient = testing::known_model_package(g);
    patient.meta.phase_count = 10;
    patient.meta.volume_min_ml = -100;
    patient.meta.volume_max_ml = 800;
    patient.meta.flow_min_ml_s = -600;
    patient.meta.flow_max_ml_s = 600;
    volume::write_patient(path("patient.vdb"), patient);
  }
  void write_spirometer(double rate_hz) const {
    write("sim.toml",
          fmt::format("[device]\nbackend = \"sim\"\nrate_hz = {}\nseed = 7\n", rate_hz));
  }

  // A bridge's TOML on `host`, reaching the other host by unicast, with `topics` ([[out]] and
  // [[in]] tables) and more [dds] keys.
  std::string write_bridge(const std::string& name, const Host& host, const std::string& topics,
                           const std::string& more_dds = "") const {
    const Host& other = &host == &a_ ? b_ : a_;
    write(name, fmt::format("[dds]\npeers = [\"{}\"]\ninterface = \"{}\"\n{}\n{}", other.address,
                            host.link, more_dds, topics));
    return path(name);
  }

  // CYCLONEDDS_URI for a plain DDS program on `host`: what a ROS 2 user writes for unicast.
  std::string cyclone_uri(const Host& host) const {
    const Host& other = &host == &a_ ? b_ : a_;
    return fmt::format(
        "<CycloneDDS><Domain Id=\"any\"><General><Interfaces><NetworkInterface name=\"{}\"/>"
        "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
        "<ParticipantIndex>auto</ParticipantIndex><Peers><Peer address=\"{}\"/></Peers>"
        "</Discovery></Domain></CycloneDDS>",
        host.link, other.address);
  }

  // Starts `command` in `host`'s namespace on its bus and waits for a line starting `ready`.
  // `environment` holds more NAME=VALUE pairs.
  Process& start(const Host& host, const std::string& name, std::vector<std::string> command,
                 const std::string& ready, std::vector<std::string> environment = {}) {
    std::vector<std::string> argv = {ip_,     "netns",        "exec",
                                     host.ns, "/usr/bin/env", "TIDAL_DOMAIN=" + host.domain};
    argv.insert(argv.end(), environment.begin(), environment.end());
    argv.insert(argv.end(), command.begin(), command.end());
    processes_.push_back(std::make_unique<Process>(
        Process{name, std::make_unique<ChildProcess>(argv, ChildProcess::Stderr::IntoStdout), ""}));
    Process& process = *processes_.back();
    EXPECT_TRUE(process.wait_for(ready)) << name << " did not say \"" << ready << "\":\n"
                                         << process.said;
    return process;
  }
  Process& start_bridge(const Host& host, const std::string& name, const std::string& config) {
    return start(host, name, {TIDAL_BRIDGE_EXE, "--config", config}, "tidal-bridge: ready");
  }
  Process& start_model(const Host& host) {
    return start(host, "tidal-model",
                 {TIDAL_MODEL_EXE, "--patient", path("patient.vdb"), "--threads", "1"},
                 "tidal-model: ready");
  }
  Process& start_recorder(const Host& host, const std::string& file,
                          std::vector<std::string> topics) {
    std::vector<std::string> command = {TIDAL_EXE, "record", "-o", path(file)};
    command.insert(command.end(), topics.begin(), topics.end());
    return start(host, "tidal record", command, "tidal record: recording");
  }
  Process& start_spirometry(const Host& host) {
    return start(host, "tidal-spirometry", {TIDAL_SPIROMETRY_EXE, "--config", path("sim.toml")},
                 "tidal-spirometry: ready");
  }
  Process& start_reader(const Host& host, const std::string& topic, const std::string& type,
                        const std::string& qos, int depth, const std::string& file) {
    const msg::Descriptor& descriptor = *msg::find_descriptor(type);
    return start(host, "ros2_reader",
                 {TIDAL_ROS2_READER_EXE, "read", topic, type, qos, std::to_string(depth),
                  type_hash(descriptor), path(file)},
                 "ready", {"CYCLONEDDS_URI=" + cyclone_uri(host)});
  }
  static void stop(Process& process) {
    EXPECT_EQ(process.stop(), 0) << process.name << ":\n" << process.said;
  }

  // Runs the npm decoder over what a plain reader took (file of ros2_reader lines).
  void expect_foxglove_decodes(const std::string& file, const msg::Descriptor& type) {
    std::ofstream samples(path(file + ".foxglove"));
    for (const nlohmann::json& line : json_lines(path(file)))
      samples << nlohmann::json{{"type", std::string(type.type_name)},
                                {"schema_text", std::string(type.schema_text)},
                                {"cdr_hex", line["cdr_hex"]},
                                {"value", line["value"]}}
                     .dump()
              << "\n";
    samples.close();
    const testing::Result node =
        testing::run({TIDAL_NODE_EXE, TIDAL_DDS_SAMPLES_MJS, path(file + ".foxglove")});
    EXPECT_EQ(node.exit_code, 0) << node.output;
  }

  // A bus subscriber of `host`'s domain, made here in the test's own process.
  template <typename T>
  std::unique_ptr<bus::Subscriber<T>> subscribe(const Host& host, const std::string& topic) {
    ::setenv("TIDAL_DOMAIN", host.domain.c_str(), 1);
    auto subscriber = std::make_unique<bus::Subscriber<T>>(topic);
    ::unsetenv("TIDAL_DOMAIN");
    return subscriber;
  }

  std::string ip_;
  Host a_, b_;
  std::filesystem::path folder_;
  std::vector<std::unique_ptr<Process>> processes_;
};

int run_seconds() {
  const char* text = std::getenv("TIDAL_BRIDGE_RUN_S");
  const int seconds = text ? std::atoi(text) : 10;
  return seconds > 0 ? seconds : 10;
}

constexpr std::string_view kSurrogateOut =
    "[[out]]\ntopic = \"/breathing/surrogate\"\ntype = \"SurrogateSample\"\n";
constexpr std::string_view kSurrogateIn =
    "[[in]]\ntopic = \"/breathing/surrogate\"\ntype = \"SurrogateSample\"\n";

TEST_F(TwoHosts, CarryEverySurrogateSampleAsTheBusBytesAndHostBsFieldsEqualHostAsBitForBit) {
  const int seconds = run_seconds();
  write_patient();
  write_spirometer(50);
  const std::string config_a = write_bridge(
      "a.toml", a_,
      std::string(kSurrogateOut) + "[[out]]\ntopic = \"/model/info\"\ntype = \"ModelInfo\"\n");
  const std::string config_b = write_bridge("b.toml", b_, std::string(kSurrogateIn));
  // Host B first, everything listening, so that sample 1 is the first that crosses.
  Process& bridge_b = start_bridge(b_, "bridge B", config_b);
  Process& model_b = start_model(b_);
  Process& record_b =
      start_recorder(b_, "b.mcap", {"/breathing/surrogate", "/model/field", "/model/info"});
  Process& reader =
      start_reader(b_, "rt/breathing/surrogate", "SurrogateSample", "reliable", 50, "reader.jsonl");
  Process& model_a = start_model(a_);
  Process& record_a =
      start_recorder(a_, "a.mcap", {"/breathing/surrogate", "/model/field", "/model/info"});
  Process& bridge_a = start_bridge(a_, "bridge A", config_a);
  ASSERT_TRUE(bridge_a.wait_for("tidal-bridge: out /breathing/surrogate: 2 DDS readers"))
      << bridge_a.said;
  ASSERT_TRUE(bridge_b.wait_for("tidal-bridge: in /breathing/surrogate: 1 DDS writer"))
      << bridge_b.said;
  ASSERT_TRUE(reader.wait_for("matched")) << reader.said;

  Process& spirometry = start_spirometry(a_);
  std::this_thread::sleep_for(std::chrono::seconds(seconds));
  stop(spirometry);
  const std::uint64_t published =
      spirometry.number_before("samples", "tidal-spirometry: stopped").value_or(0);
  ASSERT_GT(published, std::uint64_t(seconds) * 25) << spirometry.said;
  std::this_thread::sleep_for(2s);  // the last samples and fields cross and are recorded
  for (Process* process : {&reader, &bridge_a, &bridge_b, &model_a, &model_b, &record_a, &record_b})
    stop(*process);

  // Host A's bus: samples 1..N, in order.
  const std::vector<Logged> on_a =
      logged<msg::SurrogateSample>(path("a.mcap"), "/breathing/surrogate");
  ASSERT_EQ(on_a.size(), published);
  for (std::size_t i = 0; i < on_a.size(); ++i) ASSERT_EQ(on_a[i].seq, i + 1);

  // The plain DDS reader: every one, once, in order, with the bus's bytes.
  const std::vector<nlohmann::json> taken = json_lines(path("reader.jsonl"));
  ASSERT_EQ(taken.size(), published) << reader.said;
  for (std::size_t i = 0; i < taken.size(); ++i) {
    ASSERT_EQ(taken[i]["seq"].get<std::uint64_t>(), i + 1);
    ASSERT_TRUE(same_bytes_padded(taken[i]["cdr_hex"].get<std::string>(), on_a[i].cdr))
        << "sample " << i + 1 << ": " << taken[i]["cdr_hex"] << " vs " << hex(on_a[i].cdr);
  }
  EXPECT_NE(reader.said.find(fmt::format("done received={} lost=0", published)), std::string::npos)
      << reader.said;
  expect_foxglove_decodes("reader.jsonl", msg::SurrogateSample::descriptor());

  // Host B's bus: the same samples, the same bytes.
  const std::vector<Logged> on_b =
      logged<msg::SurrogateSample>(path("b.mcap"), "/breathing/surrogate");
  ASSERT_EQ(on_b.size(), published);
  for (std::size_t i = 0; i < on_b.size(); ++i) {
    ASSERT_EQ(on_b[i].seq, i + 1);
    ASSERT_EQ(on_b[i].cdr, on_a[i].cdr) << "sample " << i + 1;
  }

  // Host B's model computed from the bridged surrogate what host A's computed, bit for bit.
  const auto fields_a = digests(path("a.mcap"));
  const auto fields_b = digests(path("b.mcap"));
  ASSERT_EQ(fields_a.size(), published);
  ASSERT_EQ(fields_b.size(), published);
  for (const auto& [seq, digest] : fields_a) {
    ASSERT_TRUE(fields_b.contains(seq)) << "no field on host B for surrogate sample " << seq;
    EXPECT_TRUE(same_field(digest, fields_b.at(seq))) << "surrogate sample " << seq;
  }

  EXPECT_EQ(bridge_a.number_before("written to DDS", "tidal-bridge: stopped: out /breathing"),
            published)
      << bridge_a.said;
  EXPECT_EQ(bridge_a.number_before("missed on the bus", "tidal-bridge: stopped: out /breathing"),
            0u);
  EXPECT_EQ(bridge_b.number_before("published on the bus", "tidal-bridge: stopped: in"), published)
      << bridge_b.said;
  EXPECT_EQ(bridge_b.number_before("lost on DDS", "tidal-bridge: stopped: in"), 0u);
  EXPECT_EQ(bridge_b.number_before("not decoded", "tidal-bridge: stopped: in"), 0u);
  std::printf(
      "%llu surrogate samples in %d s: all reached the plain DDS reader and host B; %zu "
      "fields equal\n",
      static_cast<unsigned long long>(published), seconds, fields_b.size());
}

TEST_F(TwoHosts, ShowRos2NamesTypesAndQosInDiscoveryAndLatchModelInfoForLateJoiners) {
  write_patient();
  const std::string config_a =
      write_bridge("a.toml", a_,
                   std::string(kSurrogateOut) +
                       "[[out]]\ntopic = \"/model/info\"\ntype = \"ModelInfo\"\n"
                       "[[out]]\ntopic = \"/haptics/needle\"\ntype = \"NeedleState\"\n");
  Process& model_a = start_model(a_);
  Process& bridge_a = start_bridge(a_, "bridge A", config_a);

  // What `ros2 topic info -v` reads: the DDS publications and their QoS, seen from host B.
  Process& discovery = start(b_, "ros2_reader discover", {TIDAL_ROS2_READER_EXE, "discover", "4"},
                             "", {"CYCLONEDDS_URI=" + cyclone_uri(b_)});
  discovery.said += discovery.child->read_all(20s);
  EXPECT_EQ(discovery.child->wait(), 0);
  std::map<std::string, nlohmann::json> publications;
  std::istringstream lines(discovery.said);
  for (std::string line; std::getline(lines, line);)
    if (line.starts_with("{")) {
      const nlohmann::json publication = nlohmann::json::parse(line);
      publications[publication["topic"].get<std::string>()] = publication;
    }
  struct Expected {
    std::string topic;
    const msg::Descriptor& type;
    std::string reliability, durability;
    int depth;
  };
  for (const Expected& want :
       {Expected{"rt/breathing/surrogate", msg::SurrogateSample::descriptor(), "reliable",
                 "volatile", 50},
        Expected{"rt/model/info", msg::ModelInfo::descriptor(), "reliable", "transient_local", 1},
        Expected{"rt/haptics/needle", msg::NeedleState::descriptor(), "best_effort", "volatile",
                 5}}) {
    ASSERT_TRUE(publications.contains(want.topic)) << want.topic << " not seen:\n"
                                                   << discovery.said;
    const nlohmann::json& seen = publications[want.topic];
    EXPECT_EQ(seen["type"], services::bridge::dds_type_name(want.type)) << want.topic;
    EXPECT_EQ(seen["reliability"], want.reliability) << want.topic;
    EXPECT_EQ(seen["durability"], want.durability) << want.topic;
    EXPECT_EQ(seen["history"], "keep_last") << want.topic;
    EXPECT_EQ(seen["depth"], want.depth) << want.topic;
    EXPECT_EQ(seen["user_data"], "typehash=" + type_hash(want.type) + ";") << want.topic;
  }
  EXPECT_EQ(publications["rt/breathing/surrogate"]["type"],
            "tidal_msgs::msg::dds_::SurrogateSample_");

  // A reader that joins seconds after /model/info was published gets it as soon as it matches.
  std::this_thread::sleep_for(1s);
  Process& late = start_reader(b_, "rt/model/info", "ModelInfo", "latched", 1, "info.jsonl");
  ASSERT_TRUE(late.wait_for("matched", 10s)) << late.said;
  const auto matched = Clock::now();
  while (json_lines(path("info.jsonl")).empty() && Clock::now() - matched < 5s)
    std::this_thread::sleep_for(10ms);
  const double after_match_s = std::chrono::duration<double>(Clock::now() - matched).count();
  stop(late);
  const std::vector<nlohmann::json> infos = json_lines(path("info.jsonl"));
  ASSERT_EQ(infos.size(), 1u) << late.said;
  auto info_a = subscribe<msg::ModelInfo>(a_, "/model/info");
  const bus::Sample<msg::ModelInfo> latest = info_a->latest();
  ASSERT_TRUE(latest);
  EXPECT_TRUE(same_bytes_padded(infos[0]["cdr_hex"].get<std::string>(), msg::encode_cdr(*latest)));
  EXPECT_EQ(infos[0]["value"]["patient"], std::string(latest->patient.view()));
  expect_foxglove_decodes("info.jsonl", msg::ModelInfo::descriptor());
  std::printf("the late reader had /model/info %.3f s after it matched\n", after_match_s);
  stop(bridge_a);
  stop(model_a);
}

TEST_F(TwoHosts, ResumeOnHostBWithinTwoSecondsAfterKillAndLinkDownWithoutBlockingHostA) {
  write_spirometer(50);
  const std::string config_a = write_bridge("a.toml", a_, std::string(kSurrogateOut));
  const std::string config_b = write_bridge("b.toml", b_, std::string(kSurrogateIn));
  Process& record_a = start_recorder(a_, "a.mcap", {"/breathing/surrogate"});
  Process& bridge_a = start_bridge(a_, "bridge A", config_a);  // before the first sample
  Process& spirometry = start_spirometry(a_);
  auto on_b = subscribe<msg::SurrogateSample>(b_, "/breathing/surrogate");
  // The newest header.seq above `above` on host B's bus within `timeout`, and when it came.
  auto next_on_b = [&](std::uint64_t above, std::chrono::milliseconds timeout)
      -> std::optional<std::pair<std::uint64_t, Clock::time_point>> {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      on_b->wait(20ms);
      if (const auto sample = on_b->latest(); sample && sample->header.seq > above)
        return std::pair{sample->header.seq, Clock::now()};
    }
    return std::nullopt;
  };

  Process* bridge_b = &start_bridge(b_, "bridge B", config_b);
  const auto first = next_on_b(0, 20s);
  ASSERT_TRUE(first) << "nothing reached host B:\n" << bridge_a.said << bridge_b->said;

  // kill -9 of host B's bridge; host A goes on; a new bridge B takes the bus topic over.
  bridge_b->child->signal(SIGKILL);
  bridge_b->child->wait();
  const auto before_kill = next_on_b(0, 100ms);
  std::this_thread::sleep_for(2s);
  bridge_b = &start_bridge(b_, "bridge B again", config_b);
  const auto restarted = Clock::now();
  const auto after_kill = next_on_b(before_kill ? before_kill->first : first->first, 10s);
  ASSERT_TRUE(after_kill) << "host B did not resume after its bridge was restarted";
  const double resumed_kill_s =
      std::chrono::duration<double>(after_kill->second - restarted).count();
  EXPECT_LE(resumed_kill_s, 2.0);

  // The link down for 5 s.
  ip({"-n", b_.ns, "link", "set", b_.link, "down"});
  const auto down_seq = next_on_b(0, 100ms);
  const std::uint64_t last_before = down_seq ? down_seq->first : after_kill->first;
  std::this_thread::sleep_for(5s);
  ip({"-n", b_.ns, "link", "set", b_.link, "up"});
  const auto up = Clock::now();
  const auto after_link = next_on_b(last_before, 10s);
  ASSERT_TRUE(after_link) << "host B did not resume after the link came back";
  const double resumed_link_s = std::chrono::duration<double>(after_link->second - up).count();
  EXPECT_LE(resumed_link_s, 2.0);
  std::this_thread::sleep_for(1s);

  stop(spirometry);
  stop(*bridge_b);
  stop(bridge_a);
  stop(record_a);
  // Host A never waited for B: its bus has every sample in order, its bridge read every one.
  const std::vector<Logged> on_a =
      logged<msg::SurrogateSample>(path("a.mcap"), "/breathing/surrogate");
  const std::uint64_t published =
      spirometry.number_before("samples", "tidal-spirometry: stopped").value_or(0);
  ASSERT_EQ(on_a.size(), published);
  for (std::size_t i = 0; i < on_a.size(); ++i) ASSERT_EQ(on_a[i].seq, i + 1);
  EXPECT_EQ(bridge_a.number_before("missed on the bus", "tidal-bridge: stopped: out"), 0u)
      << bridge_a.said;
  EXPECT_EQ(bridge_a.number_before("written to DDS", "tidal-bridge: stopped: out"), published);
  std::printf(
      "host B resumed %.3f s after its bridge was restarted (kill -9) and %.3f s after the link "
      "came back; host A published %llu samples without a gap\n",
      resumed_kill_s, resumed_link_s, static_cast<unsigned long long>(published));
}

TEST_F(TwoHosts, LoseNoReliableSampleAtFivePercentInjectedLoss) {
  write_spirometer(100);
  // Cyclone's own loss injection: each bridge drops 50 of every 1000 packets it sends.
  write("loss.xml",
        "<CycloneDDS><Domain Id=\"any\"><Internal><Test><XmitLossiness>50</XmitLossiness>"
        "</Test></Internal></Domain></CycloneDDS>");
  const std::string needle_out = "[[out]]\ntopic = \"/test/needle\"\ntype = \"NeedleState\"\n";
  const std::string needle_in = "[[in]]\ntopic = \"/test/needle\"\ntype = \"NeedleState\"\n";
  const std::string config_a = write_bridge("a.toml", a_, std::string(kSurrogateOut) + needle_out,
                                            "cyclone_config = \"loss.xml\"");
  const std::string config_b = write_bridge("b.toml", b_, std::string(kSurrogateIn) + needle_in,
                                            "cyclone_config = \"loss.xml\"");
  Process& bridge_b = start_bridge(b_, "bridge B", config_b);
  Process& record_b = start_recorder(b_, "b.mcap", {"/breathing/surrogate", "/test/needle"});
  Process& bridge_a = start_bridge(a_, "bridge A", config_a);
  ASSERT_TRUE(bridge_a.wait_for("tidal-bridge: out /breathing/surrogate: 1 DDS reader", 20s))
      << bridge_a.said;
  ASSERT_TRUE(bridge_b.wait_for("tidal-bridge: in /breathing/surrogate: 1 DDS writer", 20s))
      << bridge_b.said;
  Process& spirometry = start_spirometry(a_);
  // A best-effort stream beside it, published from here on host A's bus: its losses show that
  // packets are being dropped.
  ::setenv("TIDAL_DOMAIN", a_.domain.c_str(), 1);
  auto needle = std::make_unique<bus::Publisher<msg::NeedleState>>("/test/needle");
  ::unsetenv("TIDAL_DOMAIN");
  constexpr int kNeedles = 2000;
  for (int i = 1; i <= kNeedles; ++i) {
    msg::NeedleState state;
    state.header.seq = std::uint64_t(i);
    needle->publish(state);
    std::this_thread::sleep_for(4ms);
  }
  stop(spirometry);
  std::this_thread::sleep_for(3s);  // the last retransmissions
  stop(bridge_a);
  stop(bridge_b);
  stop(record_b);
  needle.reset();
  const std::uint64_t published =
      spirometry.number_before("samples", "tidal-spirometry: stopped").value_or(0);
  const std::vector<Logged> on_b =
      logged<msg::SurrogateSample>(path("b.mcap"), "/breathing/surrogate");
  ASSERT_EQ(on_b.size(), published) << bridge_b.said;
  for (std::size_t i = 0; i < on_b.size(); ++i) ASSERT_EQ(on_b[i].seq, i + 1);
  const std::size_t needles = logged<msg::NeedleState>(path("b.mcap"), "/test/needle").size();
  EXPECT_LT(needles, std::size_t(kNeedles)) << "no best-effort sample was lost: was loss injected?";
  EXPECT_GT(needles, std::size_t(kNeedles) * 8 / 10);
  EXPECT_EQ(bridge_b.number_before("lost on DDS", "tidal-bridge: stopped: in rt/breathing"), 0u)
      << bridge_b.said;
  std::printf(
      "at 5 %% injected loss: %llu of %llu reliable surrogate samples, %zu of %d best-effort "
      "needle samples\n",
      static_cast<unsigned long long>(on_b.size()), static_cast<unsigned long long>(published),
      needles, kNeedles);
}

TEST_F(TwoHosts, NeverBridgeBackOutWhatAnotherBridgeBroughtIn) {
  write_spirometer(50);
  const std::string config_a = write_bridge("a.toml", a_, std::string(kSurrogateOut));
  const std::string config_b = write_bridge("b.toml", b_, std::string(kSurrogateIn));
  const std::string config_back = write_bridge("back.toml", b_, std::string(kSurrogateOut));
  Process& spirometry = start_spirometry(a_);
  Process& bridge_a = start_bridge(a_, "bridge A", config_a);
  Process& bridge_b = start_bridge(b_, "bridge B", config_b);
  auto on_b = subscribe<msg::SurrogateSample>(b_, "/breathing/surrogate");
  for (int i = 0; i < 500 && !on_b->latest(); ++i) on_b->wait(20ms);
  ASSERT_TRUE(on_b->latest()) << bridge_b.said;
  // A second bridge on host B told to send /breathing/surrogate out: it would go round.
  Process& back = start_bridge(b_, "bridge back", config_back);
  EXPECT_TRUE(back.wait_for(
      "tidal-bridge: out /breathing/surrogate: not bridged while tidal-bridge (process ", 10s))
      << back.said;
  std::this_thread::sleep_for(2s);
  stop(back);
  stop(spirometry);
  stop(bridge_b);
  stop(bridge_a);
  EXPECT_EQ(back.number_before("written to DDS", "tidal-bridge: stopped: out"), 0u) << back.said;
  EXPECT_GT(back.number_before("not bridged back", "tidal-bridge: stopped: out").value_or(0), 0u)
      << back.said;
}

TEST(TidalBridge, ExitsTwoOnBadUsageAndOneOnAFileItCannotUse) {
  const testing::Result no_flag = testing::run({TIDAL_BRIDGE_EXE});
  EXPECT_EQ(no_flag.exit_code, 2) << no_flag.output;
  EXPECT_TRUE(testing::contains(no_flag.output, "--config")) << no_flag.output;

  const std::filesystem::path file =
      std::filesystem::temp_directory_path() / fmt::format("tidal-bridge-{}.toml", ::getpid());
  std::ofstream(file) << "[[out]]\ntopic = \"/model/field\"\ntype = \"MotionField\"\n";
  const testing::Result field = testing::run({TIDAL_BRIDGE_EXE, "--config", file.string()});
  std::filesystem::remove(file);
  EXPECT_EQ(field.exit_code, 1) << field.output;
  EXPECT_TRUE(testing::contains(field.output, file.string() +
                                                  ":3:8: [[out]] key \"type\" is "
                                                  "MotionField, which is never bridged"))
      << field.output;
  EXPECT_TRUE(testing::contains(field.output, "bridge /breathing/surrogate")) << field.output;

  // Cyclone's own configuration, refused by Cyclone: the bridge says where to look.
  const std::filesystem::path xml = file.string() + ".xml";
  std::ofstream(xml) << "<CycloneDDS><Domain><NoSuchThing>1</NoSuchThing></Domain></CycloneDDS>";
  std::ofstream(file) << "[dds]\ncyclone_config = \"" << xml.filename().string()
                      << "\"\n[[out]]\ntopic = \"/a\"\ntype = \"Clock\"\n";
  const testing::Result xml_refused = testing::run({TIDAL_BRIDGE_EXE, "--config", file.string()});
  std::filesystem::remove(file);
  std::filesystem::remove(xml);
  EXPECT_EQ(xml_refused.exit_code, 1) << xml_refused.output;
  EXPECT_TRUE(testing::contains(xml_refused.output,
                                file.string() + ": [dds] Cyclone DDS refused its configuration"))
      << xml_refused.output;
}

}  // namespace
}  // namespace tidal
