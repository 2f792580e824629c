// tidal record: bus topics into an MCAP log (the logic is libs/recording/recorder).
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "cli.hpp"
#include "program/flags.hpp"
#include "recording/recorder.hpp"

namespace tidal::cli {
namespace {

using namespace std::chrono_literals;

struct RecordFlags {
  std::vector<std::string> topics;
  std::string output;
  bool all = false;
  std::vector<std::string> exclude;
  std::string compression = "zstd";
  std::uint64_t split_bytes = 0;
  double split_duration_s = 0;
  double duration_s = 0;
  std::vector<std::string> fields{"digest"};
  std::string launch;
};

std::chrono::nanoseconds seconds(double s) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(s));
}

// --fields digest | every N | all
void set_field_mode(const std::vector<std::string>& words, recording::RecorderOptions& options) {
  const std::string usage = "--fields: give digest, every N (N 1 or more) or all";
  if (words.size() == 1 && words[0] == "digest") {
    options.fields = recording::FieldMode::Digest;
  } else if (words.size() == 1 && words[0] == "all") {
    options.fields = recording::FieldMode::All;
  } else if (words.size() == 2 && words[0] == "every") {
    std::size_t used = 0;
    long long n = 0;
    try {
      n = std::stoll(words[1], &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != words[1].size() || n < 1)
      throw BadUsage(fmt::format("{} (got '{}')", usage, words[1]));
    options.fields = recording::FieldMode::Every;
    options.field_every = std::uint64_t(n);
  } else {
    throw BadUsage(usage);
  }
}

recording::RecorderOptions options_of(const RecordFlags& flags) {
  recording::RecorderOptions options;
  options.file = flags.output;
  options.topics = flags.topics;
  // `--fields digest /a`: the option takes up to two words; a second after digest or all is a
  // topic.
  std::vector<std::string> fields = flags.fields;
  if (fields.size() == 2 && fields[0] != "every") {
    options.topics.push_back(fields[1]);
    fields.resize(1);
  }
  options.all = flags.all;
  options.exclude = flags.exclude;
  options.compression = *log::compression_from_name(flags.compression);
  options.split_bytes = flags.split_bytes;
  options.split_duration = seconds(flags.split_duration_s);
  if (!options.all && options.topics.empty())
    throw BadUsage(
        "name the topics to record (names or globs such as '/breathing/*'), or give --all");
  set_field_mode(fields, options);
  if (!flags.launch.empty()) options.launch_file = flags.launch;
  options.about["compression"] = flags.compression;
  options.about["tidal"] = TIDAL_VERSION;
  return options;
}

void print_counts(const std::vector<recording::TopicCount>& counts) {
  fmt::print("{:<32} {:<20} {:>10} {:>8}\n", "TOPIC", "TYPE", "RECORDED", "MISSED");
  std::uint64_t missed = 0;
  for (const auto& topic : counts) {
    fmt::print("{:<32} {:<20} {:>10} {:>8}\n", topic.topic, topic.type.empty() ? "-" : topic.type,
               topic.recorded, topic.missed);
    if (!topic.problem.empty())
      fmt::print(stderr, "tidal record: {}: {}\n", topic.topic, topic.problem);
    missed += topic.missed;
  }
  if (missed > 0)
    fmt::print(stderr,
               "tidal record: missed {} samples (the recorder fell behind the bus; the counts "
               "are in the log's tidal.missed metadata)\n",
               missed);
}

void record(const RecordFlags& flags) {
  recording::RecorderOptions options = options_of(flags);
  recording::Recorder recorder(options);
  recorder.discover();
  fmt::print("tidal record: recording to {} (fields: {})\n", options.file.string(),
             recording::field_mode_name(options.fields, options.field_every));
  std::fflush(stdout);
  const auto start = std::chrono::steady_clock::now();
  const auto end = flags.duration_s > 0 ? start + seconds(flags.duration_s)
                                        : std::chrono::steady_clock::time_point::max();
  while (!interrupted && std::chrono::steady_clock::now() < end && !recorder.failure()) {
    for (const std::string& topic : recorder.discover()) {
      fmt::print("tidal record: found {}\n", topic);
      std::fflush(stdout);
    }
    sleep_unless_interrupted(std::min(end, std::chrono::steady_clock::now() + 100ms));
  }
  const std::vector<recording::TopicCount> counts = recorder.stop();  // throws what failed
  print_counts(counts);
  for (const auto& file : recorder.files()) fmt::print("tidal record: wrote {}\n", file.string());
}

void add_record_command(CLI::App& app) {
  static RecordFlags flags;
  CLI::App* cmd = app.add_subcommand(
      "record", "Record bus topics into an MCAP log (docs/recording.md); Ctrl-C ends it");
  cmd->add_option("TOPICS", flags.topics,
                  "Topic names or globs ('*' matches any characters, / included)");
  cmd->add_option("-o,--output", flags.output, "The log to write (FILE.mcap)")
      ->required()
      ->check(program::file_ending({".mcap"}));
  cmd->add_flag("--all", flags.all, "Every topic of the domain, also those that appear later");
  cmd->add_option("--exclude", flags.exclude, "Topic names or globs never to record");
  cmd->add_option("--compression", flags.compression, "Chunk compression (default zstd)")
      ->check(CLI::IsMember({"zstd", "lz4", "none"}));
  cmd->add_option("--split-size", flags.split_bytes,
                  "Start a new file FILE_N.mcap once one holds this much (e.g. 2GB, 500MB)")
      ->transform(CLI::AsSizeValue(true));
  cmd->add_option("--split-duration", flags.split_duration_s,
                  "Start a new file after this many seconds of log time")
      ->check(program::number_above(0, 1e6));
  cmd->add_option("--duration", flags.duration_s, "Stop after this many seconds (default: Ctrl-C)")
      ->check(program::number_above(0, 1e6));
  cmd->add_option("--fields", flags.fields,
                  "Motion fields: digest (default: a MotionFieldDigest on TOPIC/digest), "
                  "every N (every Nth field whole, and every digest), all")
      ->expected(1, 2);
  cmd->add_option("--launch", flags.launch, "The station's launch file, attached to the log")
      ->check(CLI::ExistingFile);
  cmd->callback([] { record(flags); });
}

const Verb record_verb{"record", add_record_command};

}  // namespace
}  // namespace tidal::cli
