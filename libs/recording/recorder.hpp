// Recording bus topics into MCAP logs (`tidal record`): one reader thread per topic reads every
// sample in order with next(), one writer thread writes the log, so neither a slow disk nor a
// slow topic holds up another topic (and nothing here can slow a publisher: the bus never
// waits for readers).
//
//   recording::Recorder recorder({.file = "run.mcap", .topics = {"/breathing/*"}});
//   while (!stop) { recorder.discover(); sleep(100 ms); }   // picks up topics that appear
//   for (const auto& topic : recorder.stop()) print(topic.topic, topic.recorded, topic.missed);
//
// Samples a reader could not keep up with (the bus overwrote them first) are counted per topic,
// by the bus's missed_before(), and stored in each file's "tidal.missed" metadata, written again
// after the chunks they count when they change (at most once a second), so that a recorder
// killed with SIGKILL leaves the counts of what it wrote. A topic that
// appears while recording is read from its first sample when it was named exactly, else from
// the one that is newest when discovery finds it (those before it count as missed).
// Motion fields are recorded as MotionFieldDigest on `<topic>/digest` by default
// (docs/recording.md). Open chunks are written at least every chunk_max_age + 50 ms.
// A Recorder belongs to the thread that made it. The constructor throws Error (bad options, a
// file that cannot be written); discover() never throws; stop() throws log::Error when the log
// could not be finished; a write failure on the writer thread stops the recording, and
// failure() says what it was.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "base/error.hpp"
#include "log/compression.hpp"

namespace tidal::recording {

struct RecorderError : Error {
  using Error::Error;
};

// What becomes of MotionField topics.
enum class FieldMode {
  Digest,  // a MotionFieldDigest per field on <topic>/digest, no voxels
  Every,   // every Nth field whole on <topic> (field_every), every field's digest as above
  All,     // every field whole on <topic>
};

struct RecorderOptions {
  std::filesystem::path file;          // FILE.mcap; split: FILE_0.mcap, FILE_1.mcap, ...
  std::vector<std::string> topics{};   // names or globs ('*' and '?' match '/' too)
  bool all = false;                    // every topic of the domain
  std::vector<std::string> exclude{};  // names or globs never recorded
  log::Compression compression = log::Compression::Zstd;
  std::uint64_t split_bytes = 0;               // a new file past this size; 0: never
  std::chrono::nanoseconds split_duration{0};  // ... or after this much log time
  FieldMode fields = FieldMode::Digest;
  std::uint64_t field_every = 1;                       // N of FieldMode::Every
  std::optional<std::filesystem::path> launch_file{};  // attached to every file
  std::map<std::string, std::string> about{};          // more "tidal.recording" metadata
  // Samples read but not yet written; a reader waits (and may then miss samples, counted) past it.
  std::size_t queue_bytes = std::size_t{512} << 20;
  // Half a second, so that a recorder delayed by a busy machine still loses less than one.
  std::chrono::nanoseconds chunk_max_age = std::chrono::milliseconds(500);
};

// The name of file `index` of a recording split into several: run.mcap -> run_0.mcap.
std::filesystem::path split_file(const std::filesystem::path& file, std::size_t index);

// Whether `topic` is one `patterns` names (exact names or fnmatch globs).
bool matches_any(const std::vector<std::string>& patterns, const std::string& topic);

// "digest", "every N", "all": as the flag and the metadata say it.
std::string field_mode_name(FieldMode mode, std::uint64_t every);

struct TopicCount {
  std::string topic;
  std::string type;            // its type's short name; "" if it never carried a known type
  std::uint64_t recorded = 0;  // samples read (each gives one message, or two with Every)
  std::uint64_t missed = 0;    // samples the bus overwrote before they were read
  std::string problem;         // why the topic could not be recorded, if it could not
};

class Recorder {
 public:
  // Checks the options, opens the first file and starts reading the topics named exactly.
  explicit Recorder(RecorderOptions options);
  ~Recorder();  // stop() if it was not called, errors ignored
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  // Starts reading topics of the domain that appeared since the last call and are selected
  // (and watching ModelInfo topics for the model hash). Returns the topics it started.
  std::vector<std::string> discover();
  // Reads what is left, writes it, the missed counts and the summary, and closes the log.
  // Returns every topic's counts, sorted by topic. Idempotent.
  std::vector<TopicCount> stop();
  // The files written so far (more than one with a split).
  std::vector<std::filesystem::path> files() const;
  // Set when writing failed; the recording has stopped.
  std::optional<std::string> failure() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace tidal::recording
