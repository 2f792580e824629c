// The demo station end to end (launch/stations/demo.toml): real processes started by
// `tidal launch` on a private domain, a small phantom (32³, its model built once into
// build/tests/e2e-data by the station's own tasks), short runs. What is checked: readiness in
// dependency order, a respawn after kill -9 of each service, no child left after kill -9 of
// the launcher, reverse-order stop with exit 0 and nothing in /dev/shm, a child that ignores
// SIGINT and SIGTERM killed at its timeout, a component swapped and a process remapped by the
// launch file alone, and bad launch files refused with exit 2 before anything starts.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <fstream>
#include <iterator>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/subscriber.hpp"
#include "msg/process_status.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"

namespace tidal {
namespace {

using namespace std::chrono_literals;
using msg::ProcessEntry;
using Clock = std::chrono::steady_clock;

const std::string kDemo = std::string(TIDAL_SOURCE_DIR) + "/launch/stations/demo.toml";
const std::string kReplay = std::string(TIDAL_SOURCE_DIR) + "/launch/stations/replay.toml";
const std::string kData = TIDAL_E2E_DATA;  // the phantom and models, kept between runs
#ifdef TIDAL_E2E_RENDER
constexpr bool kRender = true;  // tidal-render is built: the demo station runs it offscreen
#else
constexpr bool kRender = false;
#endif
const std::vector<std::string> kServices = [] {
  std::vector<std::string> services{"emulator", "spirometry", "model", "haptics"};
  if (kRender) services.push_back("render");
  return services;
}();

int free_tcp_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address);
  socklen_t size = sizeof address;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &size);
  ::close(fd);
  return ntohs(address.sin_port);
}

bool alive(pid_t pid) {
  if (::kill(pid, 0) != 0) return false;
  std::ifstream stat(fmt::format("/proc/{}/stat", pid));
  std::string text((std::istreambuf_iterator<char>(stat)), {});
  const std::size_t close = text.rfind(')');
  return close == std::string::npos || text.substr(close + 2, 1) != "Z";  // a zombie is dead
}

class Station : public testing::PrivateDomain {
 protected:
  void SetUp() override {
    PrivateDomain::SetUp();
    run_dir_ = std::filesystem::temp_directory_path() / fmt::format("tidal-e2e-{}", domain_);
    std::filesystem::remove_all(run_dir_);
  }
  void TearDown() override {
    launcher_.reset();
    PrivateDomain::TearDown();
    if (!HasFailure()) std::filesystem::remove_all(run_dir_);
  }

  std::vector<std::string> command(const std::string& file, std::vector<std::string> args) {
    std::vector<std::string> argv{TIDAL_EXE,
                                  "launch",
                                  file,
                                  "--lines",
                                  "--run-dir",
                                  run_dir_.string(),
                                  "out=" + kData,
                                  "size=32",
                                  "grid=24",
                                  fmt::format("port={}", free_tcp_port()),
                                  fmt::format("render={}", kRender),
                                  "render_size=48x48",
                                  "render_frames=1000000"};
    argv.insert(argv.end(), args.begin(), args.end());
    return argv;
  }
  void launch(std::vector<std::string> args = {}, const std::string& file = kDemo) {
    launcher_.emplace(command(file, std::move(args)), testing::ChildProcess::Stderr::IntoStdout);
  }

  // Reads the launcher's lines until every name in `names` is ready; the order they became so.
  std::vector<std::string> wait_ready(const std::vector<std::string>& names,
                                      std::chrono::seconds timeout = 240s) {
    std::vector<std::string> ready;
    const std::regex ready_line(R"(\[launch\] ([a-z0-9-]+): ready after .*)");
    const auto deadline = Clock::now() + timeout;
    while (ready.size() < names.size() && Clock::now() < deadline) {
      const auto line = next_line(deadline);
      if (!line) break;
      std::smatch match;
      if (std::regex_match(*line, match, ready_line) &&
          std::find(names.begin(), names.end(), match[1]) != names.end())
        ready.push_back(match[1]);
    }
    return ready;
  }
  std::optional<std::string> next_line(Clock::time_point deadline) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    auto line = launcher_->read_line(std::max(left, 1ms));
    if (line) output_ += *line + "\n";
    return line;
  }
  // SIGINT, then the launcher's exit code and all it printed.
  int stop() {
    launcher_->signal(SIGINT);
    while (next_line(Clock::now() + 60s)) {
    }
    const std::optional<int> code = launcher_->wait_for(30s);
    return code ? *code : -1;
  }
  // The newest /station/status, once every process in it is ready and `wanted` holds.
  std::optional<msg::ProcessStatus> status_when(
      bus::Subscriber<msg::ProcessStatus>& status,
      const std::function<bool(const msg::ProcessStatus&)>& wanted,
      std::chrono::seconds timeout = 30s) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      while (launcher_->read_line(0ms)) {
      }  // keep its pipe from filling up
      if (auto sample = status.latest(); sample && wanted(*sample)) return *sample;
      status.wait(10ms);
    }
    return std::nullopt;
  }
  static const ProcessEntry* entry(const msg::ProcessStatus& status, const std::string& name) {
    for (const ProcessEntry& e : status.processes)
      if (std::string_view(e.name) == name) return &e;
    return nullptr;
  }
  static bool all_ready(const msg::ProcessStatus& status, const std::vector<std::string>& names) {
    for (const std::string& name : names) {
      const ProcessEntry* e = entry(status, name);
      if (!e || e->state != ProcessEntry::STATE_READY || e->pid == 0) return false;
    }
    return true;
  }
  std::vector<std::string> lines_matching(const std::string& pattern) const {
    std::vector<std::string> found;
    const std::regex expression(pattern);
    std::istringstream in(output_);
    for (std::string line; std::getline(in, line);)
      if (std::regex_search(line, expression)) found.push_back(line);
    return found;
  }

  std::filesystem::path run_dir_;
  std::optional<testing::ChildProcess> launcher_;
  std::string output_;
};

TEST_F(Station, ReachesReadyInDependencyOrderAndStopsInReverseWithExitZero) {
  launch();
  std::vector<std::string> everyone{"record"};
  everyone.insert(everyone.end(), kServices.begin(), kServices.end());
  const std::vector<std::string> ready = wait_ready(everyone);
  ASSERT_EQ(ready.size(), everyone.size()) << output_;
  auto position = [&](const std::string& name) {
    return std::find(ready.begin(), ready.end(), name) - ready.begin();
  };
  EXPECT_LT(position("record"), position("emulator"));  // it records from the start to the end
  EXPECT_LT(position("emulator"), position("spirometry"));
  EXPECT_LT(position("spirometry"), position("model"));
  EXPECT_LT(position("model"), position("haptics"));
  if (kRender) {
    EXPECT_LT(position("model"), position("render"));
  }
  // Each started only after what it comes after was ready.
  std::vector<std::pair<std::string, std::string>> dependencies{
      {"spirometry", "emulator"}, {"model", "spirometry"}, {"haptics", "model"}};
  if (kRender) dependencies.emplace_back("render", "model");
  for (const auto& [process, after] : dependencies)
    EXPECT_LT(output_.find(fmt::format("[launch] {}: ready", after)),
              output_.find(fmt::format("[launch] {}: started", process)))
        << output_;
  bus::Subscriber<msg::ProcessStatus> status{"/station/status"};
  EXPECT_TRUE(status_when(status, [](const msg::ProcessStatus& s) {
    return all_ready(s, kServices);
  })) << "/station/status never showed every service ready";

  const auto stopping = Clock::now();
  EXPECT_EQ(stop(), 0) << output_;
  const double stop_s = std::chrono::duration<double>(Clock::now() - stopping).count();
  std::vector<std::string> stopped;
  for (const std::string& line : lines_matching(R"(\[launch\] [a-z]+: stopped with exit code 0)"))
    stopped.push_back(line.substr(9, line.find(':') - 9));
  // Reverse `after` order: haptics and render (after the model, in either order) first, the
  // recorder last.
  std::vector<std::string> expected_stop{"haptics", "model", "spirometry", "emulator", "record"};
  if (kRender) {
    const auto render = std::find(stopped.begin(), stopped.end(), "render");
    EXPECT_LT(render - stopped.begin(), 2) << output_;
    if (render != stopped.end()) stopped.erase(render);
  }
  EXPECT_EQ(stopped, expected_stop) << output_;
  EXPECT_FALSE(lines_matching(R"(\[launch\] stopped cleanly)").empty()) << output_;
  for (const std::string& name : everyone)
    EXPECT_GT(std::filesystem::file_size(run_dir_ / (name + ".log")), 0u) << name;
  std::printf("[ measured ] SIGINT to exit 0: %.3f s; %s", stop_s,
              fmt::format("{}\n", fmt::join(lines_matching(R"(stopped with)"), "\n")).c_str());
}

// Each topic's publisher sequence numbers in a log, in the order they were recorded.
std::map<std::string, std::vector<std::uint64_t>> sequences_in(const std::filesystem::path& log) {
  const testing::Result cat = testing::tidal({"log", "cat", log.string()});
  EXPECT_EQ(cat.exit_code, 0) << cat.output.substr(0, 2000);
  const std::regex record(R"re(^\{"topic":"([^"]+)","type":"[^"]*","sequence":([0-9]+),)re");
  std::map<std::string, std::vector<std::uint64_t>> sequences;
  std::istringstream lines(cat.output);
  std::smatch match;
  for (std::string line; std::getline(lines, line);)
    if (std::regex_search(line, match, record))
      sequences[match[1]].push_back(std::stoull(match[2]));
  return sequences;
}

// The samples the recorder counted as missed, per topic (`tidal log info`'s "missed N").
std::map<std::string, std::uint64_t> missed_in(const std::filesystem::path& log) {
  const testing::Result info = testing::tidal({"log", "info", log.string()});
  EXPECT_EQ(info.exit_code, 0) << info.output;
  const std::regex row(R"(^\s+(/\S+)\s.*missed ([0-9]+))");
  std::map<std::string, std::uint64_t> missed;
  std::istringstream lines(info.output);
  std::smatch match;
  for (std::string line; std::getline(lines, line);)
    if (std::regex_search(line, match, row)) missed[match[1]] = std::stoull(match[2]);
  return missed;
}

TEST_F(Station, RespawnsEachServiceKilledWithSigkillAndIsReadyAgain) {
  launch();
  ASSERT_EQ(wait_ready(kServices).size(), kServices.size()) << output_;
  bus::Subscriber<msg::ProcessStatus> status{"/station/status"};
  auto everyone_ready = [](const msg::ProcessStatus& s) { return all_ready(s, kServices); };
  for (const std::string& service : kServices) {
    const auto before = status_when(status, everyone_ready);
    ASSERT_TRUE(before) << service;
    const pid_t victim = entry(*before, service)->pid;
    const std::uint32_t restarts = entry(*before, service)->restarts;
    const auto killed = Clock::now();
    ASSERT_EQ(::kill(victim, SIGKILL), 0) << service;
    const auto after = status_when(status, [&](const msg::ProcessStatus& s) {
      const ProcessEntry* e = entry(s, service);
      return e && e->pid != victim && e->restarts == restarts + 1 && everyone_ready(s);
    });
    ASSERT_TRUE(after) << service << " was not ready again after kill -9";
    EXPECT_EQ(entry(*after, service)->exit_code, -SIGKILL);
    std::printf("[ measured ] %-10s kill -9 -> READY again: %.3f s\n", service.c_str(),
                std::chrono::duration<double>(Clock::now() - killed).count());
  }
  EXPECT_EQ(stop(), 0) << output_;

  // The recorder ran through every kill: in its log, each topic's sequence goes on (a respawned
  // publisher takes its segment over and counts on) without a gap it did not count as missed.
  const std::filesystem::path log = run_dir_ / "station.mcap";
  const auto missed = missed_in(log);
  const auto sequences = sequences_in(log);
  for (const char* topic : {"/breathing/surrogate", "/model/field/digest", "/haptics/needle"})
    EXPECT_TRUE(sequences.contains(topic)) << topic << " is not in the log";
  for (const auto& [topic, seqs] : sequences) {
    std::uint64_t gaps = 0;
    int restarts = 0;
    for (std::size_t i = 1; i < seqs.size(); ++i) {
      if (seqs[i] <= seqs[i - 1])
        ++restarts;
      else
        gaps += seqs[i] - seqs[i - 1] - 1;
    }
    const std::string counted_as = topic == "/model/field/digest" ? "/model/field" : topic;
    const std::uint64_t counted = missed.contains(counted_as) ? missed.at(counted_as) : 0;
    // At most: a publisher killed between two samples can leave the reader counting one it never
    // published (seen once on /haptics/device), but a gap never goes uncounted.
    EXPECT_LE(gaps, counted) << topic << ": gaps the recorder did not count as missed";
    if (topic == "/breathing/surrogate" || topic == "/station/status") {
      EXPECT_EQ(gaps, 0u) << topic;  // 50 Hz or slower: its history outlasts any kill
    }
    std::printf("[ measured ] %-22s %6zu recorded, %3llu gaps, %d restarts\n", topic.c_str(),
                seqs.size(), static_cast<unsigned long long>(gaps), restarts);
    EXPECT_EQ(restarts, 0) << topic << ": its sequence started again";
  }
}

TEST_F(Station, KillingTheLauncherWithSigkillLeavesNoChildAndARestartCleansUp) {
  launch({"record=false"});
  ASSERT_EQ(wait_ready(kServices).size(), kServices.size()) << output_;
  bus::Subscriber<msg::ProcessStatus> status{"/station/status"};
  const auto seen =
      status_when(status, [](const msg::ProcessStatus& s) { return all_ready(s, kServices); });
  ASSERT_TRUE(seen);
  std::vector<pid_t> children;
  for (const ProcessEntry& e : seen->processes) children.push_back(e.pid);
  launcher_->signal(SIGKILL);
  EXPECT_EQ(launcher_->wait(), -SIGKILL);
  for (const pid_t child : children) {
    const auto deadline = Clock::now() + 5s;
    while (alive(child) && Clock::now() < deadline) std::this_thread::sleep_for(10ms);
    EXPECT_FALSE(alive(child)) << "child " << child << " survived the launcher";
  }
  // Their segments are left (they were killed): a clean restart takes them over, its stop
  // removes them, and `tidal doctor` finds nothing.
  output_.clear();
  launch({"record=false"});
  ASSERT_EQ(wait_ready(kServices).size(), kServices.size()) << output_;
  EXPECT_EQ(stop(), 0) << output_;
  const testing::Result doctor = testing::tidal({"doctor"});
  EXPECT_EQ(doctor.exit_code, 0) << doctor.output;
  EXPECT_TRUE(testing::contains(doctor.output, "nothing stale")) << doctor.output;
}

// A field digest without the recorder's own fields and the service's count (header.seq): the
// surrogate sample it came from, v, v', flags and the hash of the displacements.
std::set<std::string> field_digests(const std::filesystem::path& log) {
  const testing::Result cat =
      testing::tidal({"log", "cat", log.string(), "--topics", "/model/field/digest"});
  EXPECT_EQ(cat.exit_code, 0) << cat.output;
  std::set<std::string> digests;
  std::istringstream lines(cat.output);
  for (std::string line; std::getline(lines, line);) {
    const std::size_t at = line.find("\"surrogate_seq\"");
    if (at != std::string::npos) digests.insert(line.substr(at));
  }
  return digests;
}

TEST_F(Station, ReplayOfTheDemosLogThroughAFreshModelReproducesItsFieldDigests) {
  launch();
  ASSERT_EQ(wait_ready(kServices).size(), kServices.size()) << output_;
  const auto until = Clock::now() + 3s;
  while (next_line(until)) {
  }
  ASSERT_EQ(stop(), 0) << output_;
  const std::filesystem::path live = run_dir_.string() + "-live";
  std::filesystem::remove_all(live);
  std::filesystem::rename(run_dir_, live);
  const std::set<std::string> recorded = field_digests(live / "station.mcap");
  ASSERT_GT(recorded.size(), 20u) << "the live run recorded too few fields";

  launch({"log=" + (live / "station.mcap").string()}, kReplay);
  while (next_line(Clock::now() + 120s)) {
  }  // the station stops once the log has been played
  EXPECT_EQ(launcher_->wait_for(30s), std::optional<int>(0)) << output_;
  const std::set<std::string> replayed = field_digests(run_dir_ / "replay.mcap");
  std::vector<std::string> missing;
  std::set_difference(recorded.begin(), recorded.end(), replayed.begin(), replayed.end(),
                      std::back_inserter(missing));
  EXPECT_TRUE(missing.empty()) << missing.size() << " of " << recorded.size()
                               << " live field digests not reproduced, the first: "
                               << missing.front();
  std::printf("[ measured ] %zu live field digests, %zu replayed, %zu not reproduced\n",
              recorded.size(), replayed.size(), missing.size());
  if (!HasFailure()) std::filesystem::remove_all(live);
}

TEST_F(Station, SwapsTheSpirometerForItsFileBackendByAnArgument) {
  launch({"spirometer=file", "record=false", "haptics=false"});
  ASSERT_EQ(wait_ready({"spirometry", "model"}).size(), 2u) << output_;
  EXPECT_TRUE(lines_matching(R"(\[launch\] emulator: started)").empty()) << output_;
  bus::Subscriber<msg::SurrogateSample> surrogate{"/breathing/surrogate"};
  ASSERT_EQ(surrogate.wait(5s), bus::WaitResult::Ready);
  EXPECT_EQ(std::string_view(surrogate.latest()->source), "file");
  EXPECT_EQ(stop(), 0) << output_;
}

TEST_F(Station, RemapsAProcesssTopicsFromTheLaunchFileAlone) {
  const std::filesystem::path file =
      run_dir_.parent_path() / fmt::format("{}-remapped.toml", domain_);
  std::ofstream(file) << fmt::format(R"(
[[include]]
file = "{}"
args = {{ spirometer = "file", record = false, haptics = false, model_ready = "first-sample" }}
[[process]]  # the spirometer's samples under another name; its code is unchanged
name = "spirometry"
executable = "tidal-spirometry"
args = ["--config", "${{run_dir}}/spirometer-file.toml"]
remap = {{ "/breathing/surrogate" = "/lab/breathing" }}
ready = "/breathing/surrogate"
[[process]]  # and the model reading them there, its fields under a namespace
name = "model"
executable = "tidal-model"
args = ["--patient", "{}/patient-b.vdb", "--grid", "24"]
remap = {{ "/breathing/surrogate" = "/lab/breathing" }}
namespace = "/trainee2"
after = ["spirometry"]
ready = "/model/field"
)",
                                     kDemo, kData);
  launch({}, file.string());
  ASSERT_EQ(wait_ready({"spirometry", "model"}).size(), 2u) << output_;
  bus::Subscriber<msg::SurrogateSample> lab{"/lab/breathing"};
  EXPECT_EQ(lab.wait(5s), bus::WaitResult::Ready);
  std::vector<std::string> topics;
  for (const bus::TopicInfo& topic : bus::list_topics(bus::domain())) topics.push_back(topic.topic);
  EXPECT_NE(std::find(topics.begin(), topics.end(), "/trainee2/model/field"), topics.end())
      << fmt::format("{}", fmt::join(topics, " "));
  EXPECT_EQ(std::find(topics.begin(), topics.end(), "/breathing/surrogate"), topics.end());
  EXPECT_EQ(stop(), 0) << output_;
  std::filesystem::remove(file);
}

TEST_F(Station, AChildIgnoringSigintAndSigtermIsKilledAtItsTimeout) {
  const std::filesystem::path file =
      run_dir_.parent_path() / fmt::format("{}-stubborn.toml", domain_);
  std::ofstream(file) << R"(
[[process]]
name = "clock"
executable = "tidal"
args = ["topic", "pub", "/station/clock", "Clock", "{}", "--rate", "20"]
[[process]]
name = "stubborn"
executable = "sh"
args = ["-c", "trap '' INT TERM; echo deaf; while :; do sleep 0.05; done"]
after = ["clock"]
ready = "output:deaf"
sigint_timeout_s = 0.5
sigterm_timeout_s = 0.5
)";
  launcher_.emplace(std::vector<std::string>{TIDAL_EXE, "launch", file.string(), "--lines",
                                             "--run-dir", run_dir_.string()},
                    testing::ChildProcess::Stderr::IntoStdout);
  ASSERT_EQ(wait_ready({"clock", "stubborn"}, 30s).size(), 2u) << output_;
  const auto stopping = Clock::now();
  EXPECT_EQ(stop(), 1) << output_;  // not a clean stop: one had to be killed
  const double stop_s = std::chrono::duration<double>(Clock::now() - stopping).count();
  EXPECT_EQ(lines_matching(R"(\[launch\] stubborn: still running: SIGTERM)").size(), 1u) << output_;
  EXPECT_EQ(lines_matching(R"(\[launch\] stubborn: still running: SIGKILL)").size(), 1u) << output_;
  EXPECT_EQ(
      lines_matching(R"(stubborn: stopped with signal 9 .* \(killed at its timeout\))").size(), 1u)
      << output_;
  // The clock comes before it, so it stopped after it, cleanly.
  EXPECT_EQ(lines_matching(R"(\[launch\] clock: stopped with exit code 0)").size(), 1u) << output_;
  EXPECT_LT(output_.find("stubborn: stopped"), output_.find("clock: stopped"));
  std::printf("[ measured ] stop with a deaf child (0.5 s + 0.5 s timeouts): %.3f s\n", stop_s);
  std::filesystem::remove(file);
}

TEST_F(Station, BadLaunchFilesExitWith2AndStartNothing) {
  const std::filesystem::path folder = run_dir_.parent_path() / fmt::format("{}-bad", domain_);
  std::filesystem::create_directories(folder);
  const std::string marker = (folder / "started").string();
  // Every file starts a process that would leave the marker, before its mistake.
  const std::string starts = fmt::format(
      "[[process]]\nname = \"first\"\nexecutable = \"sh\"\nargs = [\"-c\", \"touch {}\"]\n"
      "ready = \"started\"\n",
      marker);
  const std::vector<std::pair<std::string, std::string>> cases{
      {"syntax", starts + "[[process]]\nname = \"a\nexecutable = \"sh\"\n"},
      {"unknown key",
       starts + "[[process]]\nname = \"a\"\nexecutable = \"sh\"\nrespwn = \"always\"\n"},
      {"wrong type", starts + "[[process]]\nname = \"a\"\nexecutable = \"sh\"\nafter = 3\n"},
      {"missing executable",
       starts + "[[process]]\nname = \"a\"\nexecutable = \"tidal-nonexistent\"\n"},
      {"unknown after",
       starts + "[[process]]\nname = \"a\"\nexecutable = \"sh\"\nafter = [\"b\"]\n"},
      {"cyclic after", starts +
                           "[[process]]\nname = \"a\"\nexecutable = \"sh\"\nafter = [\"b\"]\n"
                           "[[process]]\nname = \"b\"\nexecutable = \"sh\"\nafter = [\"a\"]\n"},
      {"argument never given",
       starts + "[[process]]\nname = \"a\"\nexecutable = \"sh\"\nargs = [\"${port}\"]\n"},
  };
  const std::regex located(R"(bad\.toml:[0-9]+:[0-9]+: )");
  for (const auto& [what, text] : cases) {
    std::ofstream(folder / "bad.toml") << text;
    for (const bool check : {false, true}) {
      std::vector<std::string> args{"launch", (folder / "bad.toml").string(), "--run-dir",
                                    (folder / "run").string()};
      if (check) args.push_back("--check");
      const testing::Result result = testing::tidal(args);
      EXPECT_EQ(result.exit_code, 2) << what << ": " << result.output;
      EXPECT_TRUE(std::regex_search(result.output, located)) << what << ": " << result.output;
      EXPECT_FALSE(std::filesystem::exists(marker)) << what << ": something was started";
      EXPECT_FALSE(std::filesystem::exists(folder / "run")) << what << ": a run folder was made";
    }
  }
  std::filesystem::remove_all(folder);
}

}  // namespace
}  // namespace tidal
