// tidal play: an MCAP log back onto the bus (the logic is libs/recording/player), with keys
// on a terminal.
#include <fmt/format.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "cli.hpp"
#include "program/flags.hpp"
#include "recording/player.hpp"

namespace tidal::cli {
namespace {

using recording::Command;

struct PlayFlags {
  std::string file;
  double rate = 1;
  bool loop = false;
  double start_s = 0;
  double end_s = -1;  // -1: the log's end
  std::vector<std::string> topics;
  std::vector<std::string> remap;
  bool clock = false;
  bool paused = false;
  std::string lockstep;
  std::string lockstep_field = "/model/field";
  double lockstep_timeout_s = 5;
};

// Keys from a terminal, read one at a time without echo; the terminal is restored at the end.
class Keys {
 public:
  Keys() {
    if (!::isatty(STDIN_FILENO) || ::tcgetattr(STDIN_FILENO, &saved_) != 0) return;
    termios raw = saved_;
    raw.c_lflag &= tcflag_t(~(ICANON | ECHO));  // ISIG stays: Ctrl-C still stops
    raw.c_cc[VMIN] = 0;
    raw.c_cc[VTIME] = 0;
    active_ = ::tcsetattr(STDIN_FILENO, TCSANOW, &raw) == 0;
  }
  ~Keys() {
    if (active_) ::tcsetattr(STDIN_FILENO, TCSANOW, &saved_);
  }
  Keys(const Keys&) = delete;
  Keys& operator=(const Keys&) = delete;

  int fd() const { return active_ ? STDIN_FILENO : -1; }

  // What the keys typed so far ask for: space, s, q, → and ← (ESC [ C, ESC [ D).
  std::optional<Command> command() {
    char byte = 0;
    while (active_ && ::read(STDIN_FILENO, &byte, 1) == 1) {
      typed_ += byte;
      if (typed_ == "\x1b" || typed_ == "\x1b[") continue;
      const std::string key = std::exchange(typed_, {});
      if (key == " ") return Command::TogglePause;
      if (key == "s") return Command::Step;
      if (key == "q") return Command::Stop;
      if (key == "\x1b[C") return Command::SeekForward;
      if (key == "\x1b[D") return Command::SeekBack;
    }
    return std::nullopt;
  }

 private:
  termios saved_{};
  bool active_ = false;
  std::string typed_;
};

std::map<std::string, std::string> remaps(const std::vector<std::string>& pairs) {
  std::map<std::string, std::string> remap;
  for (const std::string& pair : pairs) {
    const auto colon = pair.find(':');
    if (colon == std::string::npos || colon == 0 || colon + 1 == pair.size())
      throw BadUsage(fmt::format(
          "--remap {}: give FROM:TO, e.g. /breathing/surrogate:/replay/surrogate", pair));
    remap[pair.substr(0, colon)] = pair.substr(colon + 1);
  }
  return remap;
}

recording::PlayerOptions options_of(const PlayFlags& flags) {
  if (flags.end_s >= 0 && flags.end_s < flags.start_s)
    throw BadUsage(fmt::format("--end {} is before --start {}", flags.end_s, flags.start_s));
  recording::PlayerOptions options;
  options.file = flags.file;
  options.rate = flags.rate;
  options.loop = flags.loop;
  options.start_s = flags.start_s;
  if (flags.end_s >= 0) options.end_s = flags.end_s;
  options.topics = flags.topics;
  options.remap = remaps(flags.remap);
  options.clock = flags.clock;
  options.paused = flags.paused;
  options.lockstep_topic = flags.lockstep;
  options.lockstep_field_topic = flags.lockstep_field;
  options.lockstep_timeout = std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::duration<double>(flags.lockstep_timeout_s));
  return options;
}

double percentile_ms(std::vector<std::int64_t> values, double fraction) {
  if (values.empty()) return 0;
  const auto at = values.begin() + std::ptrdiff_t(fraction * double(values.size() - 1));
  std::nth_element(values.begin(), at, values.end());
  return double(*at) * 1e-6;
}

void play(const PlayFlags& flags) {
  recording::Player player(options_of(flags));
  for (const std::string& note : player.notes()) fmt::print("tidal play: {}\n", note);
  std::fflush(stdout);
  Keys keys;
  if (keys.fd() >= 0)
    fmt::print(stderr, "tidal play: space pauses, s steps one message, ← → seek 5 s, q stops\n");
  const auto wait = [&](std::chrono::steady_clock::time_point until) {
    while (true) {
      if (auto command = keys.command()) return *command;
      if (!sleep_unless_interrupted(until, keys.fd())) return Command::Stop;
      if (auto command = keys.command()) return *command;
      if (std::chrono::steady_clock::now() >= until) return Command::None;
    }
  };
  const auto status = [](const std::string& line) { fmt::print(stderr, "tidal play: {}\n", line); };
  const recording::PlaySummary summary = player.run(wait, status);
  const auto& late = summary.lateness_ns;
  fmt::print(
      "tidal play: published {} messages{}; lateness p50 {:.3f} ms, p99 {:.3f} ms, max {:.3f} ms\n",
      summary.published, summary.loops ? fmt::format(" ({} loops)", summary.loops) : "",
      percentile_ms(late, 0.5), percentile_ms(late, 0.99), percentile_ms(late, 1.0));
  if (summary.lockstep_timeouts > 0)
    fmt::print(stderr, "tidal play: {} times no field came within --lockstep-timeout; went on\n",
               summary.lockstep_timeouts);
  if (summary.undecodable > 0)
    fmt::print(stderr,
               "tidal play: skipped {} messages that did not decode (or found no free slot)\n",
               summary.undecodable);
}

void add_play_command(CLI::App& app) {
  static PlayFlags flags;
  CLI::App* cmd = app.add_subcommand(
      "play", "Publish a log's topics on the bus with their original timing (docs/recording.md)");
  cmd->add_option("FILE", flags.file, "The log (FILE.mcap)")->required();
  cmd->add_option("-r,--rate", flags.rate, "Playback rate (default 1; 2 is twice as fast)")
      ->check(program::number_in(1e-3, 1e3));
  cmd->add_flag("--loop", flags.loop, "Start again at the end, until Ctrl-C");
  cmd->add_option("--start", flags.start_s, "Seconds after the log's first message to start at")
      ->check(program::number_in(0, 1e9));
  cmd->add_option("--end", flags.end_s, "Seconds after the log's first message to end at")
      ->check(program::number_in(0, 1e9));
  cmd->add_option("--topics", flags.topics, "Log topics to play (names or globs; default all)");
  cmd->add_option("--remap", flags.remap, "Play log topic FROM on bus topic TO (FROM:TO)");
  cmd->add_flag("--clock", flags.clock, "Publish the log time on /station/clock (Clock)");
  cmd->add_flag("--paused", flags.paused, "Start paused (space plays, s steps)");
  cmd->add_option("--lockstep", flags.lockstep,
                  "Before each message of this topic, wait until the model has published the "
                  "field of the one before (MotionField.surrogate_seq)");
  cmd->add_option("--lockstep-field", flags.lockstep_field,
                  "The MotionField topic --lockstep waits on (default /model/field)")
      ->check(program::topic_name());
  cmd->add_option("--lockstep-timeout", flags.lockstep_timeout_s,
                  "Seconds --lockstep waits for a field before it goes on (default 5)")
      ->check(program::number_above(0, 1e6));
  cmd->callback([] { play(flags); });
}

const Verb play_verb{"play", add_play_command};

}  // namespace
}  // namespace tidal::cli
