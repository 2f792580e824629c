// `tidal record` and `tidal play` with real processes on a private TIDAL_DOMAIN (issue 10):
// deterministic replay of a recorded tidal-spirometry (sim) + tidal-model run into fresh
// model services, missed counts that equal the sequence gaps in the file, no loss while
// fields flow, and refusals.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "log/reader.hpp"
#include "msg/cdr.hpp"
#include "msg/model_info.hpp"
#include "msg/motion_field.hpp"
#include "msg/motion_field_digest.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"
#include "support/known_model.hpp"
#include "volume/patient.hpp"

namespace tidal {
namespace {

using namespace std::chrono_literals;
using testing::ChildProcess;
using Digest = msg::MotionFieldDigest;

constexpr int kGrid = 16;  // voxels per axis of the test model: 3·16³ floats a field
constexpr std::uint64_t kLiveFields = 400;  // fields of the live run (4 s at 100 Hz)

// The messages of one topic of a log, decoded, in log-time order.
template <typename T>
std::vector<T> messages_of(const std::filesystem::path& file, const std::string& topic) {
  log::Reader reader(file);
  std::vector<T> out;
  auto cursor = reader.messages({.topics = {topic}});
  while (auto view = cursor.next()) {
    T message;
    EXPECT_EQ(msg::decode_cdr(view->message.data, message), std::nullopt) << topic;
    out.push_back(message);
  }
  return out;
}

std::size_t count_of(const std::filesystem::path& file, const std::string& topic) {
  log::Reader reader(file);
  std::size_t count = 0;
  auto cursor = reader.messages({.topics = {topic}});
  while (cursor.next()) ++count;
  return count;
}

std::map<std::uint64_t, Digest> digests_by_surrogate(const std::filesystem::path& file) {
  std::map<std::uint64_t, Digest> by_seq;
  for (const Digest& d : messages_of<Digest>(file, "/model/field/digest"))
    by_seq[d.surrogate_seq] = d;
  return by_seq;
}

// Equal fields: everything the model computed (header.seq counts the service's own fields,
// so a fresh service that starts later in the log numbers them otherwise).
bool same_field(const Digest& a, const Digest& b) {
  return a.header.stamp_ns == b.header.stamp_ns && a.surrogate_seq == b.surrogate_seq &&
         a.model_hash == b.model_hash && a.volume_ml == b.volume_ml && a.flow_ml_s == b.flow_ml_s &&
         a.flags == b.flags && a.size == b.size && a.spacing_mm == b.spacing_mm &&
         a.origin_mm == b.origin_mm && a.direction == b.direction &&
         a.displacement_count == b.displacement_count && a.displacement_xxh3 == b.displacement_xxh3;
}

std::map<std::string, std::string> metadata_named(const std::filesystem::path& file,
                                                  const std::string& name) {
  log::Reader reader(file);
  std::map<std::string, std::string> all;
  for (const auto& index : reader.metadata_indexes())
    if (index.name == name)
      for (const auto& [key, value] : reader.read_metadata(index).metadata) all[key] = value;
  return all;
}

// The sum of the gaps in a sequence of header.seq values (a restart would start again at 1).
std::uint64_t gaps_in(const std::vector<std::uint64_t>& seqs) {
  std::uint64_t gaps = 0;
  for (std::size_t i = 1; i < seqs.size(); ++i) {
    EXPECT_GT(seqs[i], seqs[i - 1]) << "out of order at " << i;
    if (seqs[i] > seqs[i - 1]) gaps += seqs[i] - seqs[i - 1] - 1;
  }
  return gaps;
}

class Recording : public testing::PrivateDomain {
 protected:
  void SetUp() override {
    PrivateDomain::SetUp();
    folder_ = std::filesystem::temp_directory_path() / fmt::format("tidal-record-{}", domain_);
    std::filesystem::remove_all(folder_);
    std::filesystem::create_directories(folder_);
  }
  void TearDown() override {
    children_.clear();
    if (!HasFailure()) std::filesystem::remove_all(folder_);
    PrivateDomain::TearDown();
  }
  std::string path(const std::string& name) const { return (folder_ / name).string(); }
  void write(const std::string& name, const std::string& text) const {
    std::ofstream(folder_ / name) << text;
  }

  void write_patient(int grid) const {
    volume::Geometry g;
    g.size = {grid, grid, grid};
    g.spacing_mm = {2.0, 2.5, 3.0};
    volume::PatientPackage patient = testing::known_model_package(g);
    patient.meta.phase_count = 10;
    patient.meta.volume_min_ml = -100;
    patient.meta.volume_max_ml = 800;
    patient.meta.flow_min_ml_s = -600;
    patient.meta.flow_max_ml_s = 600;
    volume::write_patient(path("patient.vdb"), patient);
  }

  // Starts a process and waits for a line that begins with `ready`.
  ChildProcess& start(std::vector<std::string> args, const std::string& ready) {
    children_.push_back(std::make_unique<ChildProcess>(args));
    ChildProcess& child = *children_.back();
    while (auto line = child.read_line(30s))
      if (line->starts_with(ready)) return child;
    ADD_FAILURE() << args[0] << " " << args[1] << " did not print " << ready;
    return child;
  }
  ChildProcess& start_model() {
    return start({TIDAL_MODEL_EXE, "--patient", path("patient.vdb"), "--threads", "1"},
                 "tidal-model: ready");
  }
  ChildProcess& start_recorder(std::vector<std::string> args) {
    args.insert(args.begin(), {TIDAL_EXE, "record"});
    return start(args, "tidal record: recording");
  }
  // SIGINT, and its exit code 0; returns what it printed after that.
  static std::string stop(ChildProcess& process) {
    process.signal(SIGINT);
    std::string said = process.read_all(30s);
    EXPECT_EQ(process.wait(), 0) << said;
    return said;
  }

  // Waits until a field for surrogate sample `seq` (or later) is on /model/field.
  static bool wait_for_field(bus::Subscriber<msg::MotionField>& fields, std::uint64_t seq) {
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (std::chrono::steady_clock::now() < deadline) {
      while (auto field = fields.next())
        if (field->surrogate_seq >= seq) return true;
      fields.wait(50ms);
    }
    return false;
  }

  // Reads fields until none has come for half a second.
  static void wait_until_quiet(bus::Subscriber<msg::MotionField>& fields) {
    auto last = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - last < 500ms) {
      while (fields.next()) last = std::chrono::steady_clock::now();
      fields.wait(50ms);
    }
  }

  std::filesystem::path folder_;
  std::vector<std::unique_ptr<ChildProcess>> children_;
};

// A live run, recorded in digest mode once for the suite: the surrogate, the model's info and
// its fields' digests.
struct LiveRun {
  std::filesystem::path folder;  // live.mcap, patient.vdb
  std::vector<msg::SurrogateSample> surrogate;
  std::map<std::uint64_t, Digest> digests;  // by surrogate_seq
  std::string recorder_said;
};

class Replay : public Recording {
 protected:
  static std::optional<LiveRun>& live_run() {
    static std::optional<LiveRun> run;
    return run;
  }
  static void TearDownTestSuite() {
    if (live_run()) std::filesystem::remove_all(live_run()->folder);
    live_run().reset();
  }

  void SetUp() override {
    Recording::SetUp();
    if (!live_run()) record_live_run();
    ASSERT_TRUE(live_run()) << "the live run failed (first test)";
    std::filesystem::copy_file(live_run()->folder / "patient.vdb", path("patient.vdb"));
  }

  void record_live_run() {
    write_patient(kGrid);
    write("sim.toml", "[device]\nbackend = \"sim\"\nseed = 11\nrate_hz = 100\nnoise_ml = 3\n");
    write("station.toml", "# the station this run came from\n[process.model]\n");
    ChildProcess& model = start_model();
    bus::Subscriber<msg::MotionField> fields{"/model/field"};
    ChildProcess& recorder =
        start_recorder({"-o", path("live.mcap"), "/breathing/surrogate", "/model/field",
                        "/model/info", "--launch", path("station.toml")});
    ChildProcess& spirometry =
        start({TIDAL_SPIROMETRY_EXE, "--config", path("sim.toml")}, "tidal-spirometry: ready");
    ASSERT_TRUE(wait_for_field(fields, kLiveFields));
    stop(spirometry);
    wait_until_quiet(fields);  // the model has evaluated what the spirometry published
    LiveRun run;
    run.folder = folder_.string() + "-live";
    run.recorder_said = stop(recorder);
    stop(model);
    children_.clear();
    std::filesystem::remove_all(run.folder);
    std::filesystem::create_directories(run.folder);
    for (const char* name : {"live.mcap", "patient.vdb"})
      std::filesystem::copy_file(path(name), run.folder / name);
    run.surrogate = messages_of<msg::SurrogateSample>(path("live.mcap"), "/breathing/surrogate");
    run.digests = digests_by_surrogate(path("live.mcap"));
    ASSERT_GE(run.digests.size(), kLiveFields);
    std::filesystem::remove(path("patient.vdb"));
    live_run() = std::move(run);
  }
  std::string live_file() const { return (live_run()->folder / "live.mcap").string(); }

  // Plays the live run's surrogate into a fresh tidal-model with `play_args` (while `during`
  // acts on the model), records the fields' digests, and checks each against the live run's;
  // returns how many it compared.
  using During = std::function<void(ChildProcess&, bus::Subscriber<msg::MotionField>&)>;
  std::size_t replay_matches(const std::string& name, std::vector<std::string> play_args,
                             std::uint64_t from_log_ns = 0, const During& during = {}) {
    const LiveRun& run = *live_run();
    ChildProcess& model = start_model();
    bus::Subscriber<msg::MotionField> fields{"/model/field"};
    ChildProcess& recorder = start_recorder({"-o", path(name), "/model/field"});
    play_args.insert(play_args.begin(),
                     {TIDAL_EXE, "play", live_file(), "--topics", "/breathing/surrogate"});
    ChildProcess play(play_args, ChildProcess::Stderr::IntoStdout);
    if (during) during(model, fields);
    const std::string played = play.read_all(120s);
    EXPECT_EQ(play.wait(), 0) << played;
    EXPECT_TRUE(wait_for_field(fields, run.surrogate.back().header.seq)) << played;
    stop(recorder);
    stop(model);
    children_.clear();
    const std::map<std::uint64_t, Digest> replayed = digests_by_surrogate(path(name));
    std::size_t compared = 0, distinct = 0, absent = 0;
    std::set<std::uint64_t> hashes;
    for (const msg::SurrogateSample& sample : run.surrogate) {
      if (sample.header.stamp_ns < from_log_ns) continue;
      const auto live = run.digests.find(sample.header.seq);
      if (live == run.digests.end()) continue;  // the live recorder had stopped
      const auto again = replayed.find(sample.header.seq);
      if (again == replayed.end()) {
        ++absent;
        continue;
      }
      EXPECT_TRUE(same_field(live->second, again->second))
          << name << ": the field of surrogate sample " << sample.header.seq
          << " differs from the live run's (xxh3 " << std::hex << live->second.displacement_xxh3
          << " live, " << again->second.displacement_xxh3 << " replayed)";
      EXPECT_EQ(again->second.displacement_count, std::uint64_t(3 * kGrid * kGrid * kGrid));
      distinct += hashes.insert(again->second.displacement_xxh3).second;
      ++compared;
    }
    EXPECT_EQ(absent, 0u) << name << ": played surrogate samples without a field\n" << played;
    EXPECT_GT(distinct, compared / 2) << "the fields should differ from sample to sample";
    for (const auto& [seq, digest] : replayed)
      EXPECT_TRUE(run.digests.contains(seq) || seq > run.digests.rbegin()->first)
          << name << ": a field for surrogate sample " << seq << ", which the live run had not";
    return compared;
  }
};

TEST_F(Replay, RecordsDigestsTheLaunchFileAndTheModelHash) {
  const LiveRun& run = *live_run();
  log::Reader reader(live_file());
  std::map<std::string, std::string> schema_of;
  for (const auto& [id, channel] : reader.channels())
    schema_of[channel.topic] = reader.schemas().at(channel.schema_id).name;
  EXPECT_EQ(schema_of["/model/field/digest"], "tidal_msgs/msg/MotionFieldDigest");
  EXPECT_FALSE(schema_of.contains("/model/field")) << "digest mode records no whole field";
  EXPECT_EQ(schema_of["/breathing/surrogate"], "tidal_msgs/msg/SurrogateSample");
  ASSERT_EQ(reader.attachment_indexes().size(), 1u);
  const log::Attachment launch = reader.read_attachment(reader.attachment_indexes()[0]);
  EXPECT_EQ(launch.name, "station.toml");
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(launch.data.data()), launch.data.size()),
            "# the station this run came from\n[process.model]\n");
  const auto infos = messages_of<msg::ModelInfo>(live_file(), "/model/info");
  ASSERT_EQ(infos.size(), 1u);
  EXPECT_EQ(metadata_named(live_file(), "tidal.model")["/model/info"],
            fmt::format("{:016x}", infos[0].model_hash));
  EXPECT_EQ(run.digests.begin()->second.model_hash, infos[0].model_hash);
  EXPECT_EQ(metadata_named(live_file(), "tidal.recording")["fields"], "digest");
  const auto missed = metadata_named(live_file(), "tidal.missed");
  EXPECT_EQ(missed.at("/breathing/surrogate"), "0");
  EXPECT_EQ(missed.at("/model/field"), "0");
  EXPECT_TRUE(testing::contains(run.recorder_said, "/breathing/surrogate")) << run.recorder_said;
}

TEST_F(Replay, PlayedTwiceGivesTheLiveFieldsBitForBit) {
  EXPECT_GE(replay_matches("first.mcap", {}), kLiveFields);
  EXPECT_GE(replay_matches("second.mcap", {}), kLiveFields);
}

// The model stops for 3 s while the surrogate is played at 400 Hz: without lockstep it would
// fall further behind than the topic's 256 samples of history and miss samples.
TEST_F(Replay, FourTimesFasterInLockstepGivesTheLiveFieldsThoughTheModelStalls) {
  const std::uint64_t first = live_run()->surrogate.front().header.seq;
  const auto stall = [&](ChildProcess& model, bus::Subscriber<msg::MotionField>& fields) {
    ASSERT_TRUE(wait_for_field(fields, first + 50));
    model.signal(SIGSTOP);
    std::this_thread::sleep_for(3s);
    model.signal(SIGCONT);
  };
  EXPECT_GE(
      replay_matches("fast.mcap", {"--rate", "4", "--lockstep", "/breathing/surrogate"}, 0, stall),
      kLiveFields);
}

TEST_F(Replay, AfterASeekGivesTheLiveFields) {
  const std::uint64_t from = live_run()->surrogate.front().header.stamp_ns + 1'000'000'000;
  const std::size_t compared =
      replay_matches("seek.mcap", {"--start", "1", "--lockstep", "/breathing/surrogate"}, from);
  EXPECT_GE(compared, kLiveFields - 120);
}

TEST_F(Replay, RefusesATopicWhosePublisherIsAlive) {
  ChildProcess& model = start_model();
  const testing::Result played = testing::tidal({"play", live_file()});
  EXPECT_EQ(played.exit_code, 1) << played.output;
  EXPECT_TRUE(testing::contains(played.output, "/model/info")) << played.output;
  EXPECT_TRUE(testing::contains(played.output, fmt::format("process {}", model.pid())))
      << played.output;
  stop(model);
}

// A 1 kHz topic published by the test, header.seq 1, 2, ...
class Publishing {
 public:
  Publishing(const std::string& topic, int count)
      : thread_([this, topic, count] { publish(topic, count); }) {}
  ~Publishing() { thread_.join(); }
  Publishing(const Publishing&) = delete;
  Publishing& operator=(const Publishing&) = delete;
  std::atomic<int> published{0};

 private:
  void publish(const std::string& topic, int count) {
    bus::Publisher<msg::SurrogateSample> publisher{topic};
    auto next = std::chrono::steady_clock::now();
    for (int i = 1; i <= count; ++i) {
      msg::SurrogateSample sample;
      sample.header.seq = std::uint64_t(i);
      sample.volume_ml = i;
      publisher.publish(sample);
      published = i;
      // A late wake-up publishes the next sample at once but never a burst to catch up: a
      // device does not send a second's samples in a microsecond.
      next = std::max(next + 1ms, std::chrono::steady_clock::now());
      std::this_thread::sleep_until(next);
    }
    std::this_thread::sleep_for(300ms);  // readers take the last samples before it goes
  }
  std::thread thread_;
};

TEST_F(Recording, MissedCountsEqualTheGapsInTheFile) {
  ChildProcess& recorder = start_recorder({"-o", path("stall.mcap"), "/test/fast"});
  constexpr int kCount = 4000;
  {
    Publishing fast("/test/fast", kCount);
    while (fast.published < 1000) std::this_thread::sleep_for(1ms);
    recorder.signal(SIGSTOP);  // far longer than the topic's 256 samples of history last
    std::this_thread::sleep_for(1500ms);
    recorder.signal(SIGCONT);
  }
  const std::string said = stop(recorder);
  std::vector<std::uint64_t> seqs;
  for (const auto& s : messages_of<msg::SurrogateSample>(path("stall.mcap"), "/test/fast"))
    seqs.push_back(s.header.seq);
  ASSERT_FALSE(seqs.empty());
  EXPECT_EQ(seqs.front(), 1u) << "a topic named before it exists is read from its first sample";
  EXPECT_EQ(seqs.back(), std::uint64_t(kCount));
  const std::uint64_t gaps = gaps_in(seqs);
  EXPECT_GT(gaps, 500u) << "the stall should have cost samples";
  EXPECT_EQ(seqs.size() + gaps, std::uint64_t(kCount));
  EXPECT_EQ(metadata_named(path("stall.mcap"), "tidal.missed")["/test/fast"], std::to_string(gaps));
  EXPECT_TRUE(testing::contains(said, fmt::format("{} {:>8}", seqs.size(), gaps))) << said;
}

// --split-size: a new file once one holds that much, every sample in exactly one of them.
TEST_F(Recording, SplitSizeStartsANewFileOnceOneHoldsThatMuch) {
  ChildProcess& recorder = start_recorder(
      {"-o", path("split.mcap"), "/test/fast", "--split-size", "60KB", "--compression", "none"});
  constexpr int kCount = 2500;  // ~130 bytes each: ~330 KB, in chunks of 0.5 s (~65 KB)
  { Publishing fast("/test/fast", kCount); }
  const std::string said = stop(recorder);
  std::vector<std::uint64_t> seqs;
  std::size_t files = 0;
  for (; std::filesystem::exists(path(fmt::format("split_{}.mcap", files))); ++files) {
    const std::string file = path(fmt::format("split_{}.mcap", files));
    EXPECT_TRUE(testing::contains(said, "tidal record: wrote " + file)) << said;
    EXPECT_EQ(metadata_named(file, "tidal.recording")["file_index"], std::to_string(files));
    const auto in_file = messages_of<msg::SurrogateSample>(file, "/test/fast");
    ASSERT_FALSE(in_file.empty()) << file;
    for (const auto& sample : in_file) seqs.push_back(sample.header.seq);
    if (std::filesystem::exists(path(fmt::format("split_{}.mcap", files + 1)))) {
      EXPECT_GE(std::filesystem::file_size(file), 60'000u) << file << " was split too early";
    }
  }
  EXPECT_FALSE(std::filesystem::exists(path("split.mcap")));
  EXPECT_GE(files, 3u) << said;
  ASSERT_EQ(seqs.size(), std::size_t(kCount)) << said;
  for (std::size_t i = 0; i < seqs.size(); ++i) ASSERT_EQ(seqs[i], i + 1) << "sample " << i;
}

// The recorder writes its missed counts as it goes, so a recorder killed with SIGKILL leaves
// them in the file: `tidal log recover` keeps them and they equal the gaps of what it kept.
TEST_F(Recording, MissedCountsSurviveAKill) {
  ChildProcess& recorder = start_recorder({"-o", path("killed.mcap"), "/test/fast"});
  {
    Publishing fast("/test/fast", 6000);
    while (fast.published < 1000) std::this_thread::sleep_for(1ms);
    recorder.signal(SIGSTOP);
    std::this_thread::sleep_for(1500ms);
    recorder.signal(SIGCONT);
    // Two seconds on: the chunk after the stall and a tidal.missed record are on disk.
    while (fast.published < 4500) std::this_thread::sleep_for(1ms);
    recorder.signal(SIGKILL);
    EXPECT_EQ(recorder.wait(), -SIGKILL);
  }
  const testing::Result recovered =
      testing::tidal({"log", "recover", path("killed.mcap"), path("recovered.mcap")});
  ASSERT_EQ(recovered.exit_code, 0) << recovered.output;
  std::vector<std::uint64_t> seqs;
  for (const auto& s : messages_of<msg::SurrogateSample>(path("recovered.mcap"), "/test/fast"))
    seqs.push_back(s.header.seq);
  ASSERT_FALSE(seqs.empty());
  EXPECT_GT(seqs.back(), 2000u) << "the chunks after the stall should have been kept";
  // Named before it existed, the topic is read from sample 1: any before the first kept count.
  const std::uint64_t missed = (seqs.front() - 1) + gaps_in(seqs);
  EXPECT_GT(missed, 500u) << "the stall should have cost samples";
  EXPECT_EQ(metadata_named(path("recovered.mcap"), "tidal.missed")["/test/fast"],
            std::to_string(missed));
  const testing::Result info = testing::tidal({"log", "info", path("recovered.mcap")});
  EXPECT_TRUE(testing::contains(info.output, fmt::format("missed {}\n", missed))) << info.output;
}

// Seconds of the run without a stall (TIDAL_RECORD_SOAK_S; 10 in ctest, 60 by hand).
double soak_seconds() {
  const char* text = std::getenv("TIDAL_RECORD_SOAK_S");
  return text ? std::atof(text) : 10.0;
}

TEST_F(Recording, LosesNoSmallSampleWhileFieldsFlow) {
  write_patient(32);  // 393 KB fields, recorded whole
  write("sim.toml", "[device]\nbackend = \"sim\"\nseed = 3\nrate_hz = 50\n");
  const double seconds = soak_seconds();
  ChildProcess& model = start_model();
  ChildProcess& spirometry =
      start({TIDAL_SPIROMETRY_EXE, "--config", path("sim.toml")}, "tidal-spirometry: ready");
  // The topics that exist are found at the start; /test/fast, named, is read from its first sample.
  ChildProcess& recorder = start_recorder(
      {"-o", path("soak.mcap"), "--all", "/test/fast", "--fields", "all", "--compression", "lz4"});
  { Publishing fast("/test/fast", int(seconds * 1000)); }
  stop(spirometry);
  const std::string said = stop(recorder);
  stop(model);
  const auto missed = metadata_named(path("soak.mcap"), "tidal.missed");
  EXPECT_EQ(missed.at("/test/fast"), "0") << said;
  EXPECT_EQ(missed.at("/breathing/surrogate"), "0") << said;
  std::vector<std::uint64_t> fast, surrogate;
  for (const auto& s : messages_of<msg::SurrogateSample>(path("soak.mcap"), "/test/fast"))
    fast.push_back(s.header.seq);
  for (const auto& s : messages_of<msg::SurrogateSample>(path("soak.mcap"), "/breathing/surrogate"))
    surrogate.push_back(s.header.seq);
  EXPECT_EQ(fast.size(), std::size_t(seconds * 1000));
  EXPECT_EQ(gaps_in(fast), 0u);
  EXPECT_EQ(gaps_in(surrogate), 0u);
  EXPECT_GE(surrogate.size(), std::size_t(seconds * 50));
  const std::size_t fields = count_of(path("soak.mcap"), "/model/field");
  EXPECT_GE(fields, surrogate.size() / 2) << said;
  // Every chunk was written within a second of its first message.
  log::Reader reader(path("soak.mcap"));
  for (const auto& chunk : reader.chunk_indexes())
    EXPECT_LT(chunk.message_end_time_ns - chunk.message_start_time_ns, 1'000'000'000u);
  fmt::print("soak {:.0f} s: {} of /test/fast, {} surrogate samples, {} fields, {} chunks\n",
             seconds, fast.size(), surrogate.size(), fields, reader.chunk_indexes().size());
}

}  // namespace
}  // namespace tidal
