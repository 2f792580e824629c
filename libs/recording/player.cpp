#include "recording/player.hpp"

#include <fmt/format.h>
#include <fmt/std.h>

#include <algorithm>
#include <cstring>
#include <set>

#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "log/reader.hpp"
#include "msg/cdr.hpp"
#include "msg/clock.hpp"
#include "msg/header.hpp"
#include "msg/motion_field.hpp"
#include "msg/motion_field_digest.hpp"
#include "recording/recorder.hpp"

namespace tidal::recording {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

// A log topic played onto the bus.
struct Played {
  std::string log_topic;
  std::string bus_topic;
  const msg::Descriptor* type = nullptr;
  std::unique_ptr<bus::RawPublisher> publisher{};  // made at the first message for trailing types
  bool lockstep = false;
};

// The header.seq of a message whose first field is a Header; nullopt for others.
std::optional<std::uint64_t> header_seq(const msg::Descriptor& type, const std::byte* message) {
  if (type.fields.empty() || type.fields[0].nested != &msg::Header::descriptor()) return {};
  msg::Header header;
  std::memcpy(&header, message + type.fields[0].offset, sizeof header);
  return header.seq;
}

msg::Clock clock_message(std::uint64_t log_ns, double rate) {
  msg::Clock clock;
  clock.time_ns = log_ns;
  clock.rate = rate;
  return clock;
}

}  // namespace

struct Player::State {
  PlayerOptions options;
  log::Reader reader;
  std::vector<std::string> notes;
  std::map<std::uint16_t, Played> played;   // by channel id
  std::vector<std::string> log_topics;      // of the channels played, for the cursor's filter
  std::uint64_t first_ns = 0, last_ns = 0;  // the whole log's message times
  std::uint64_t range_start_ns = 0, range_end_ns = 0;
  std::optional<bus::Publisher<msg::Clock>> clock;
  std::optional<bus::Subscriber<msg::MotionField>> fields;  // with lockstep

  std::unique_ptr<log::MessageCursor> cursor;
  std::optional<log::MessageView> pending;  // the next message to play
  Clock::time_point anchor_time{};          // when the log time anchor_ns plays
  std::uint64_t anchor_ns = 0;
  std::optional<std::uint64_t> awaited_seq;  // lockstep: the field of this surrogate sample

  explicit State(PlayerOptions o) : options(std::move(o)), reader(options.file) {}

  void choose_channels();
  void refuse_live_publishers() const;
  void find_time_range();
  void open_cursor(std::uint64_t from_ns) {
    cursor.reset(new log::MessageCursor(reader.messages(
        {.start_time_ns = from_ns, .end_time_ns = range_end_ns, .topics = log_topics})));
    pending.reset();
  }
  void anchor(Clock::time_point at, std::uint64_t log_ns) {
    anchor_time = at;
    anchor_ns = log_ns;
  }
  Clock::time_point due(std::uint64_t log_ns) const {
    const double offset_ns = (double(log_ns) - double(anchor_ns)) / options.rate;
    return anchor_time + std::chrono::nanoseconds(std::int64_t(offset_ns));
  }
  std::uint64_t log_time_at(Clock::time_point at) const {
    const double ns = double((at - anchor_time).count()) * options.rate;
    return std::min(range_end_ns, anchor_ns + std::uint64_t(std::max(0.0, ns)));
  }
  std::string seconds(std::uint64_t log_ns) const {
    return fmt::format("{:.3f} s", (double(log_ns) - double(first_ns)) * 1e-9);
  }
  void publish_clock(std::uint64_t log_ns, bool paused) {
    if (clock) clock->publish(clock_message(log_ns, paused ? 0.0 : options.rate));
  }
  bool advance(PlaySummary& summary);
  void play(const log::MessageView& view, Clock::time_point due, bool on_time,
            const WaitFunction& wait, PlaySummary& summary);
  bool wait_for_field(std::uint64_t seq, const WaitFunction& wait);
};

void Player::State::choose_channels() {
  const msg::Descriptor& digest = msg::MotionFieldDigest::descriptor();
  std::set<std::string> matched, bus_topics;
  for (const auto& [id, channel] : reader.channels()) {
    const bool wanted = options.topics.empty() || matches_any(options.topics, channel.topic);
    if (!wanted) continue;
    for (const std::string& pattern : options.topics)
      if (matches_any({pattern}, channel.topic)) matched.insert(pattern);
    const auto schema = reader.schemas().find(channel.schema_id);
    const std::string type_name = schema == reader.schemas().end() ? "" : schema->second.name;
    if (type_name == digest.type_name) {
      notes.push_back(fmt::format(
          "{} holds motion field digests (MotionFieldDigest), not fields: not played; a "
          "tidal-model fed the played surrogate computes the fields again",
          channel.topic));
      continue;
    }
    const msg::Descriptor* type = msg::find_descriptor(type_name);
    if (channel.message_encoding != "cdr" || type == nullptr)
      throw PlayerError(fmt::format(
          "{}: topic {} carries '{}' in encoding '{}', which this build of tidal cannot play; "
          "leave it out with --topics",
          options.file, channel.topic, type_name, channel.message_encoding));
    const auto& data = schema->second.data;
    if (std::string_view(reinterpret_cast<const char*>(data.data()), data.size()) !=
        type->schema_text)
      throw PlayerError(fmt::format(
          "{}: topic {} carries {} with another schema than this build's (the messages/ "
          "changed since it was recorded); leave it out with --topics",
          options.file, channel.topic, type_name));
    const auto remapped = options.remap.find(channel.topic);
    Played p{.log_topic = channel.topic,
             .bus_topic = remapped == options.remap.end() ? channel.topic : remapped->second,
             .type = type};
    if (std::string problem = bus::topic_error(p.bus_topic); !problem.empty())
      throw PlayerError(
          fmt::format("cannot play {} as '{}': {}", channel.topic, p.bus_topic, problem));
    if (!bus_topics.insert(p.bus_topic).second)
      throw PlayerError(fmt::format("{}: two channels would be played on {}; --remap one of them",
                                    options.file, p.bus_topic));
    p.lockstep = !options.lockstep_topic.empty() &&
                 (options.lockstep_topic == p.log_topic || options.lockstep_topic == p.bus_topic);
    log_topics.push_back(channel.topic);
    played.emplace(id, std::move(p));
  }
  for (const std::string& pattern : options.topics)
    if (!matched.contains(pattern)) {
      std::string topics;
      for (const auto& [id, channel] : reader.channels()) topics += " " + channel.topic;
      throw PlayerError(
          fmt::format("{} has no topic {}; its topics are:{}", options.file, pattern, topics));
    }
  for (const auto& [from, to] : options.remap)
    if (!std::any_of(played.begin(), played.end(),
                     [&](const auto& entry) { return entry.second.log_topic == from; }))
      throw PlayerError(fmt::format("--remap {}:{}: the log plays no topic {}", from, to, from));
  if (played.empty())
    throw PlayerError(fmt::format("{}: nothing to play (no message topic selected)", options.file));
}

void Player::State::refuse_live_publishers() const {
  std::vector<std::string> wanted;
  for (const auto& [id, p] : played) wanted.push_back(p.bus_topic);
  if (options.clock) wanted.push_back(options.clock_topic);
  for (const bus::TopicInfo& info : bus::list_topics(bus::domain()))
    if (info.publisher_alive && !info.retired &&
        std::find(wanted.begin(), wanted.end(), info.topic) != wanted.end())
      throw PlayerError(fmt::format(
          "cannot play {}: {} publishes it (`tidal topic info {}`); stop that process, play the "
          "log's topic elsewhere with --remap {}:/other/name, or leave it out with --topics",
          info.topic, info.publisher, info.topic, info.topic));
}

void Player::State::find_time_range() {
  if (const auto& stats = reader.statistics(); stats && stats->message_count > 0) {
    first_ns = stats->message_start_time_ns;
    last_ns = stats->message_end_time_ns;
  } else {
    log::MessageCursor all = reader.messages();
    bool any = false;
    while (auto view = all.next()) {
      if (!any) first_ns = view->message.log_time_ns;
      last_ns = std::max(last_ns, view->message.log_time_ns);
      any = true;
    }
    if (!any) throw PlayerError(fmt::format("{}: the log holds no message", options.file));
  }
  range_start_ns = first_ns + std::uint64_t(options.start_s * 1e9);
  range_end_ns =
      options.end_s ? std::min(last_ns, first_ns + std::uint64_t(*options.end_s * 1e9)) : last_ns;
  if (range_start_ns > last_ns)
    throw PlayerError(fmt::format("--start {} is past the log's end ({} long)", options.start_s,
                                  seconds(last_ns)));
}

Player::Player(PlayerOptions options) : state_(std::make_unique<State>(std::move(options))) {
  State& s = *state_;
  if (!(s.options.rate > 0)) throw PlayerError("--rate must be above 0");
  s.choose_channels();
  if (!s.options.lockstep_topic.empty()) {
    const bool found = std::any_of(s.played.begin(), s.played.end(),
                                   [](const auto& entry) { return entry.second.lockstep; });
    if (!found)
      throw PlayerError(
          fmt::format("--lockstep {}: the log plays no such topic", s.options.lockstep_topic));
    s.fields.emplace(s.options.lockstep_field_topic);
  }
  s.find_time_range();
  s.refuse_live_publishers();
  for (auto& [id, p] : s.played) {
    if (p.type->trailing == nullptr)
      p.publisher = std::make_unique<bus::RawPublisher>(p.bus_topic, *p.type);
    s.notes.push_back(
        p.bus_topic == p.log_topic
            ? fmt::format("playing {} ({})", p.log_topic, p.type->name)
            : fmt::format("playing {} as {} ({})", p.log_topic, p.bus_topic, p.type->name));
  }
  if (s.options.clock) s.clock.emplace(s.options.clock_topic);
}

Player::~Player() = default;

const std::vector<std::string>& Player::notes() const {
  return state_->notes;
}
std::uint64_t Player::start_ns() const {
  return state_->range_start_ns;
}
std::uint64_t Player::end_ns() const {
  return state_->range_end_ns;
}

// The next message into `pending`; at the end, the start again with loop. False at the end.
bool Player::State::advance(PlaySummary& summary) {
  if ((pending = cursor->next())) return true;
  if (!options.loop) return false;
  ++summary.loops;
  open_cursor(range_start_ns);
  anchor(Clock::now(), range_start_ns);
  return static_cast<bool>(pending = cursor->next());
}

bool Player::State::wait_for_field(std::uint64_t seq, const WaitFunction& wait) {
  const auto deadline = Clock::now() + options.lockstep_timeout;
  while (true) {
    while (bus::Sample<msg::MotionField> field = fields->next())
      if (field->surrogate_seq == seq) return true;
    if (Clock::now() >= deadline || wait(Clock::now()) == Command::Stop) return false;
    fields->wait(std::min<Clock::duration>(deadline - Clock::now(), 20ms));
  }
}

void Player::State::play(const log::MessageView& view, Clock::time_point due, bool on_time,
                         const WaitFunction& wait, PlaySummary& summary) {
  Played& p = played.at(view.message.channel_id);
  if (p.lockstep && awaited_seq) {
    if (!wait_for_field(*awaited_seq, wait)) ++summary.lockstep_timeouts;
    // Later than its time because the model was slow: what follows keeps its spacing to this.
    if (Clock::now() > due) anchor(due = Clock::now(), view.message.log_time_ns);
  }
  if (!p.publisher) {
    const std::size_t element = std::max<std::size_t>(p.type->trailing->element_bytes, 1);
    p.publisher = std::make_unique<bus::RawPublisher>(
        p.bus_topic, *p.type,
        bus::PublisherOptions{.trailing_capacity =
                                  std::max<std::size_t>(view.message.data.size() / element, 1)});
  }
  bus::RawLoan loan = p.publisher->loan();
  if (!loan || msg::decode_cdr(*p.type, view.message.data, loan.data())) {
    ++summary.undecodable;
    return;
  }
  const std::optional<std::uint64_t> seq = header_seq(*p.type, loan.data());
  publish_clock(view.message.log_time_ns, false);
  p.publisher->publish(std::move(loan));
  ++summary.published;
  if (on_time) summary.lateness_ns.push_back((Clock::now() - due).count());
  if (p.lockstep && seq) awaited_seq = *seq;
}

PlaySummary Player::run(const WaitFunction& wait,
                        const std::function<void(const std::string&)>& status) {
  State& s = *state_;
  PlaySummary summary;
  const auto say = [&](const std::string& line) {
    if (status) status(line);
  };
  s.open_cursor(s.range_start_ns);
  s.anchor(Clock::now(), s.range_start_ns);
  bool paused = s.options.paused;
  if (paused) say(fmt::format("paused at {}", s.seconds(s.range_start_ns)));
  while (s.pending || s.advance(summary)) {
    const std::uint64_t t = s.pending->message.log_time_ns;
    const Clock::time_point due = s.due(t);
    Command command = Command::None;
    if (paused)
      command = wait(Clock::now() + 100ms);
    else if (Clock::now() < due)
      command = wait(s.options.clock ? std::min(due, Clock::now() + 100ms) : due);
    switch (command) {
      case Command::Stop:
        return summary;
      case Command::TogglePause:
        paused = !paused;
        s.anchor(Clock::now(), t);
        s.publish_clock(t, paused);
        say(fmt::format("{} at {}", paused ? "paused" : "playing", s.seconds(t)));
        continue;
      case Command::Step:
        paused = true;
        s.play(*s.pending, Clock::now(), false, wait, summary);
        s.pending.reset();
        say(fmt::format("stepped to {}", s.seconds(t)));
        continue;
      case Command::SeekForward:
      case Command::SeekBack: {
        const auto step = std::uint64_t(s.options.seek_step.count());
        const std::uint64_t to = command == Command::SeekForward
                                     ? std::min(s.range_end_ns, t + step)
                                     : std::max(s.range_start_ns, t > step ? t - step : 0);
        s.open_cursor(to);
        s.anchor(Clock::now(), to);
        say(fmt::format("at {}", s.seconds(to)));
        continue;
      }
      case Command::None:
        break;
    }
    if (paused) continue;
    if (Clock::now() < due) {
      s.publish_clock(s.log_time_at(Clock::now()), false);
      continue;
    }
    s.play(*s.pending, due, true, wait, summary);
    s.pending.reset();
  }
  // The last sample's field too, so that whoever stops the model next has every field.
  if (s.awaited_seq && !s.wait_for_field(*s.awaited_seq, wait)) ++summary.lockstep_timeouts;
  return summary;
}

}  // namespace tidal::recording
