// Playing an MCAP log back onto the bus (`tidal play`): every message at its log time, on an
// absolute schedule (start + Δlog time / rate, so lateness never adds up), with pause, step
// and seek asked for through a wait function the caller provides (a terminal, a test).
//
//   recording::Player player({.file = "run.mcap", .rate = 2});
//   player.run([](auto until) { sleep_until(until); return recording::Command::None; });
//
// Refused at construction (PlayerError naming the topic and what to do): a topic whose
// publisher is alive (the bus would refuse a second publisher anyway), a type this build does
// not know or knows with another schema. Motion field digests (MotionFieldDigest channels)
// are never played: notes() says so. With lockstep_topic, a message of that topic waits until
// the field of the one before it is on lockstep_field_topic (MotionField.surrogate_seq), so a
// slow model service computes the same sequence of fields, later.
// A Player belongs to the thread that made it. Construction throws PlayerError or log::Error;
// run() throws log::Error when the file is damaged past what was read at construction.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "base/error.hpp"

namespace tidal::recording {

struct PlayerError : Error {
  using Error::Error;
};

struct PlayerOptions {
  std::filesystem::path file;
  double rate = 1.0;                           // > 0: 2 plays twice as fast
  bool loop = false;                           // from the start again after the end
  double start_s = 0;                          // from this far after the log's first message ...
  std::optional<double> end_s{};               // ... to this far (inclusive)
  std::vector<std::string> topics{};           // log topics (names or globs); empty: all
  std::map<std::string, std::string> remap{};  // log topic -> bus topic
  bool clock = false;                          // publish Clock on clock_topic
  std::string clock_topic = "/station/clock";
  bool paused = false;           // start paused
  std::string lockstep_topic{};  // log or bus topic; empty: no lockstep
  std::string lockstep_field_topic = "/model/field";
  std::chrono::nanoseconds lockstep_timeout = std::chrono::seconds(5);
  std::chrono::nanoseconds seek_step = std::chrono::seconds(5);  // a SeekForward / SeekBack
};

// What the wait function reports: nothing (the time came), or what the user asked.
enum class Command { None, TogglePause, Step, SeekForward, SeekBack, Stop };

// Waits until `until` (or less, when input or a stop comes first) and says what came.
using WaitFunction = std::function<Command(std::chrono::steady_clock::time_point until)>;

struct PlaySummary {
  std::uint64_t published = 0;
  std::uint64_t loops = 0;                  // times the log started again (--loop)
  std::uint64_t lockstep_timeouts = 0;      // fields that did not come within the timeout
  std::uint64_t undecodable = 0;            // messages whose CDR did not decode: skipped
  std::vector<std::int64_t> lateness_ns{};  // per published message: publish time - schedule
};

class Player {
 public:
  explicit Player(PlayerOptions options);
  ~Player();
  Player(const Player&) = delete;
  Player& operator=(const Player&) = delete;

  // Lines for the user: topics left out and why (digests), the topics played and where.
  const std::vector<std::string>& notes() const;
  // Log time span played: [first, last] message of the selection, ns.
  std::uint64_t start_ns() const;
  std::uint64_t end_ns() const;
  // Plays until the end (forever with loop) or Command::Stop; `status` hears of pauses and
  // seeks ("paused at 12.3 s").
  PlaySummary run(const WaitFunction& wait,
                  const std::function<void(const std::string&)>& status = {});

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace tidal::recording
