// bench/recorder: what the recorder sustains and how well playback keeps time, each beside the
// machine's own floor measured in the same run (docs/performance.md, "Recording and playback").
//
//   throughput  libs/recording's Recorder (the code `tidal record` runs, in this process) takes
//               a topic offered faster than it can write: small SurrogateSamples, ~1 MiB and
//               24 MiB (128³) MotionFields recorded whole, uncompressed (and small ones with
//               zstd); beside it the same bytes written with write() + fdatasync to the same
//               folder, timed the same way (file opened to file synced and closed).
//   drops       a 1 kHz and a 50 Hz small topic while 128³ fields flow at 50 Hz, recorded in
//               digest mode (zstd, the default) and every field whole (--fields all, none).
//   playback    `tidal play` (the real process) of the digest recording's small topics at 1×:
//               its lateness against the schedule, beside a bare clock_nanosleep loop sleeping
//               to the same schedule (the floor).
//
//   recorder_bench [--json] [--quick] [--dir DIR] [--case NAME ...]
#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <regex>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "base/percentile.hpp"
#include "bus/publisher.hpp"
#include "log/reader.hpp"
#include "msg/motion_field.hpp"
#include "msg/surrogate_sample.hpp"
#include "recording/recorder.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using namespace tidal;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

struct Row {
  std::string name;
  std::optional<double> msgs_per_s{}, mb_per_s{}, raw_mb_per_s{};
  std::optional<std::uint64_t> dropped{};
  std::optional<double> p50_ms{}, p99_ms{}, max_ms{};  // playback rows only
};

std::string number(std::optional<double> value, int decimals) {
  return value ? fmt::format("{:.{}f}", *value, decimals) : "null";
}

void print_row(const Row& row, bool json) {
  if (json && row.p50_ms) {
    fmt::print("{{\"case\":\"{}\",\"p50_ms\":{},\"p99_ms\":{},\"max_ms\":{}}}\n", row.name,
               number(row.p50_ms, 4), number(row.p99_ms, 4), number(row.max_ms, 4));
  } else if (json) {
    fmt::print(
        "{{\"case\":\"{}\",\"msgs_per_s\":{},\"mb_per_s\":{},\"raw_mb_per_s\":{},"
        "\"dropped\":{}}}\n",
        row.name, number(row.msgs_per_s, 1), number(row.mb_per_s, 2), number(row.raw_mb_per_s, 2),
        row.dropped ? std::to_string(*row.dropped) : "null");
  } else if (row.p50_ms) {
    fmt::print("{:<18} lateness p50 {:.3f} ms, p99 {:.3f} ms, max {:.3f} ms\n", row.name,
               *row.p50_ms, *row.p99_ms, *row.max_ms);
  } else {
    const auto cell = [](std::optional<double> v, int d) { return v ? number(v, d) : "-"; };
    fmt::print("{:<18} {:>12} {:>10} {:>10} {:>9}\n", row.name, cell(row.msgs_per_s, 0),
               cell(row.mb_per_s, 1), cell(row.raw_mb_per_s, 1),
               row.dropped ? std::to_string(*row.dropped) : "-");
  }
  std::fflush(stdout);
}

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// ---- publishers

// SurrogateSamples at `rate_hz` (absolute deadlines), `burst` a tick, until `stop`.
void publish_small(const std::string& topic, double rate_hz, int burst, std::atomic<bool>& stop) {
  bus::Publisher<msg::SurrogateSample> publisher{topic};
  const auto period =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(burst / rate_hz));
  msg::SurrogateSample sample;
  for (auto next = Clock::now(); !stop.load(); next += period) {
    for (int i = 0; i < burst; ++i) {
      ++sample.header.seq;
      sample.volume_ml = double(sample.header.seq % 1000);
      publisher.publish(sample);
    }
    std::this_thread::sleep_until(next);
  }
}

// MotionFields of `size` voxels at `rate_hz` until `stop`. With `content`, each field's voxels
// are copied from it (a smooth field, as a model computes); without, only the header is
// written and the voxels are whatever the slot held (the same bytes for an uncompressed log).
void publish_fields(const std::string& topic, std::array<std::uint32_t, 3> size, double rate_hz,
                    const std::vector<float>* content, std::atomic<bool>& stop) {
  const std::size_t values = 3ull * size[0] * size[1] * size[2];
  bus::Publisher<msg::MotionField> publisher{topic, {.trailing_capacity = values}};
  const auto period =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rate_hz));
  std::uint64_t seq = 0;
  for (auto next = Clock::now(); !stop.load(); next += period) {
    if (auto field = publisher.loan()) {
      field->header.seq = ++seq;
      field->surrogate_seq = seq;
      field->size = size;
      field->displacement_mm.resize(values);
      if (content) std::memcpy(field->displacement_mm.data(), content->data(), values * 4);
      publisher.publish(std::move(field));
    }
    std::this_thread::sleep_until(next);
  }
}

std::vector<float> smooth_field(std::size_t values) {
  std::vector<float> field(values);
  for (std::size_t i = 0; i < values; ++i) field[i] = 5.0f * std::sin(float(i % 65536) * 1e-4f);
  return field;
}

// ---- the floor of throughput: the same bytes written straight to the same file system

double raw_write_mb_per_s(const fs::path& file, std::uint64_t bytes, std::size_t block) {
  std::vector<char> buffer(block);
  for (std::size_t i = 0; i < block; ++i) buffer[i] = char(i * 131);
  const auto start = Clock::now();
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(fmt::format("cannot create {}", file.string()));
  for (std::uint64_t done = 0; done < bytes;) {
    const std::size_t part = std::size_t(std::min<std::uint64_t>(block, bytes - done));
    const ssize_t written = ::write(fd, buffer.data(), part);
    if (written <= 0) throw std::runtime_error(fmt::format("write {}", file.string()));
    done += std::uint64_t(written);
  }
  if (::fdatasync(fd) != 0 || ::close(fd) != 0)
    throw std::runtime_error(fmt::format("fdatasync {}", file.string()));
  const double seconds = seconds_since(start);
  fs::remove(file);
  return double(bytes) / 1e6 / seconds;
}

// ---- throughput

struct Offer {
  std::string name;
  std::array<std::uint32_t, 3> size{};  // 0: SurrogateSamples
  log::Compression compression = log::Compression::None;
};

// One round: the recorder for `seconds`, then the raw write of as many bytes.
Row throughput_round(const Offer& offer, const fs::path& dir, double seconds, int round,
                     std::chrono::seconds pause) {
  const fs::path file = dir / (offer.name + ".mcap");
  const std::string topic = fmt::format("/bench/{}_{}", offer.name, round);
  std::atomic<bool> stop{false};
  recording::RecorderOptions options{.file = file, .topics = {topic}};
  options.compression = offer.compression;
  options.fields = recording::FieldMode::All;
  const std::size_t voxels = std::size_t(offer.size[0]) * offer.size[1] * offer.size[2];
  // Memory freed moments ago (an earlier round's files) is quick to reuse; memory free for a
  // while costs the virtual machine a fault to the host per page (free page reporting after
  // 2 s). Both writers of a round get the latter: the pause here, and the recorder's file
  // kept until the raw write is done.
  std::this_thread::sleep_for(pause);
  const auto start = Clock::now();  // the recorder's file is opened from here
  recording::Recorder recorder(options);
  std::thread publisher = voxels == 0 ? std::thread(publish_small, topic, 1e6, 1000,
                                                    std::ref(stop))  // offered 1,000,000/s
                                      : std::thread(publish_fields, topic, offer.size,
                                                    voxels * 12 > (8u << 20) ? 200.0 : 4000.0,
                                                    nullptr, std::ref(stop));  // offered 4-5 GB/s
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  stop = true;
  publisher.join();
  const std::vector<recording::TopicCount> counts = recorder.stop();  // written, synced, closed
  const double elapsed = seconds_since(start);
  const std::uint64_t bytes = fs::file_size(file);
  const std::size_t block = std::max<std::size_t>(4u << 20, voxels * 12);  // the recorder's chunks
  Row row{.name = offer.name};
  row.msgs_per_s = double(counts.at(0).recorded) / elapsed;
  row.mb_per_s = double(bytes) / 1e6 / elapsed;
  row.raw_mb_per_s = raw_write_mb_per_s(dir / (offer.name + ".raw"), bytes, block);
  row.dropped = counts.at(0).missed;
  fs::remove(file);
  return row;
}

// The median of `rounds` rounds, for the recorder and apart for the raw write: on a shared
// virtual machine other processes take bandwidth away, and also free memory that the next
// writer reuses quickly. --quick has one round and no pause: a smoke test, not a measurement.
Row throughput(const Offer& offer, const fs::path& dir, double seconds, int rounds) {
  const auto pause = rounds > 1 ? 3s : 0s;
  std::vector<Row> rows;
  for (int round = 0; round < rounds; ++round)
    rows.push_back(throughput_round(offer, dir, seconds, round, pause));
  const auto median = [&](auto by) {
    std::sort(rows.begin(), rows.end(), [&](const Row& a, const Row& b) { return by(a) < by(b); });
    return rows[rows.size() / 2];
  };
  Row row = median([](const Row& r) { return *r.mb_per_s; });
  row.raw_mb_per_s = median([](const Row& r) { return *r.raw_mb_per_s; }).raw_mb_per_s;
  return row;
}

// ---- drops of small topics while fields flow

std::vector<Row> drops(recording::FieldMode mode, const fs::path& file, double seconds,
                       const std::vector<float>& field) {
  const std::string name = mode == recording::FieldMode::Digest ? "digest" : "all";
  recording::RecorderOptions options{.file = file, .topics = {"/bench/*"}};
  options.fields = mode;
  options.compression =
      mode == recording::FieldMode::Digest ? log::Compression::Zstd : log::Compression::None;
  std::atomic<bool> stop{false};
  std::vector<std::thread> publishers;
  publishers.emplace_back(publish_small, "/bench/fast", 1000.0, 1, std::ref(stop));
  publishers.emplace_back(publish_small, "/bench/slow", 50.0, 1, std::ref(stop));
  publishers.emplace_back(publish_fields, "/bench/field",
                          std::array<std::uint32_t, 3>{128, 128, 128}, 50.0, &field,
                          std::ref(stop));
  std::this_thread::sleep_for(200ms);  // the topics exist: the glob finds them at the start
  const auto start = Clock::now();
  recording::Recorder recorder(options);
  recorder.discover();
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  stop = true;
  for (std::thread& publisher : publishers) publisher.join();
  const auto counts = recorder.stop();
  const double elapsed = seconds_since(start);
  const double file_mb_per_s = double(fs::file_size(file)) / 1e6 / elapsed;
  std::vector<Row> rows;
  for (const recording::TopicCount& topic : counts) {
    const std::string which = topic.topic == "/bench/fast"   ? "1kHz"
                              : topic.topic == "/bench/slow" ? "50Hz"
                                                             : "field";
    Row row{.name = name + ":" + which};
    row.msgs_per_s = double(topic.recorded) / seconds;
    if (which == "field") row.mb_per_s = file_mb_per_s;
    row.dropped = topic.missed;
    rows.push_back(row);
  }
  return rows;
}

// ---- playback

Row lateness_row(std::string name, std::vector<double> late_ms) {
  if (late_ms.empty()) throw std::runtime_error(name + ": nothing was measured");
  std::sort(late_ms.begin(), late_ms.end());
  const std::span<const double> sorted(late_ms);
  return {.name = std::move(name),
          .p50_ms = tidal::nearest_rank(sorted, 0.50),
          .p99_ms = tidal::nearest_rank(sorted, 0.99),
          .max_ms = sorted.back()};
}

// `tidal play FILE --topics ...` at 1×; its own lateness line: p50, p99, max in ms.
Row play(const fs::path& tidal, const fs::path& file, const fs::path& output) {
  std::vector<std::string> args = {tidal.string(), "play",        file.string(),
                                   "--topics",     "/bench/fast", "/bench/slow"};
  std::vector<char*> argv;
  for (std::string& arg : args) argv.push_back(arg.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, output.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  pid_t child = 0;
  const int spawned = ::posix_spawn(&child, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) throw std::runtime_error(fmt::format("cannot run {}", tidal.string()));
  int status = 0;
  ::waitpid(child, &status, 0);
  std::ifstream in(output);
  const std::string said{std::istreambuf_iterator<char>(in), {}};
  const std::regex line(R"(lateness p50 ([-0-9.]+) ms, p99 ([-0-9.]+) ms, max ([-0-9.]+) ms)");
  std::smatch found;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || !std::regex_search(said, found, line))
    throw std::runtime_error("tidal play failed: " + said);
  return {.name = "playback",
          .p50_ms = std::stod(found[1]),
          .p99_ms = std::stod(found[2]),
          .max_ms = std::stod(found[3])};
}

// A bare loop sleeping with clock_nanosleep to the log's schedule: the floor of any player.
Row sleep_floor(const fs::path& file) {
  log::Reader reader(file);
  std::vector<std::uint64_t> times;
  auto cursor = reader.messages({.topics = {"/bench/fast", "/bench/slow"}});
  while (auto view = cursor.next()) times.push_back(view->message.log_time_ns);
  if (times.empty()) throw std::runtime_error("the recording holds no small messages");
  timespec start{};
  ::clock_gettime(CLOCK_MONOTONIC, &start);
  const std::int64_t start_ns = start.tv_sec * 1'000'000'000LL + start.tv_nsec + 10'000'000;
  std::vector<double> late_ms;
  late_ms.reserve(times.size());
  for (const std::uint64_t time : times) {
    const std::int64_t due = start_ns + std::int64_t(time - times.front());
    const timespec until{due / 1'000'000'000, long(due % 1'000'000'000)};
    while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &until, nullptr) == EINTR) {
    }
    timespec now{};
    ::clock_gettime(CLOCK_MONOTONIC, &now);
    late_ms.push_back(double(now.tv_sec * 1'000'000'000LL + now.tv_nsec - due) / 1e6);
  }
  return lateness_row("playback_floor", std::move(late_ms));
}

struct Flags {
  bool json = false;
  bool quick = false;
  fs::path dir = "/tmp";
  std::vector<std::string> cases{};  // throughput, drops or playback rows to run; none: all
  bool runs(const std::string& name) const {
    return cases.empty() || std::find(cases.begin(), cases.end(), name) != cases.end();
  }
};

std::optional<Flags> parse(int argc, char** argv) {
  Flags flags;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--json") {
      flags.json = true;
    } else if (arg == "--quick") {
      flags.quick = true;
    } else if (arg == "--dir" && i + 1 < argc) {
      flags.dir = argv[++i];
    } else if (arg == "--case" && i + 1 < argc) {
      const std::string name = argv[++i];
      if (!std::regex_match(name, std::regex("small|small_zstd|1MiB|24MiB|drops|playback"))) {
        std::fprintf(stderr,
                     "recorder_bench: --case %s: no such case (small, small_zstd, 1MiB, 24MiB, "
                     "drops, playback)\n",
                     name.c_str());
        return std::nullopt;
      }
      flags.cases.push_back(name);
    } else {
      std::fprintf(stderr,
                   "recorder_bench: unknown argument '%s'\n"
                   "usage: recorder_bench [--json] [--quick] [--dir DIR (default /tmp)]\n"
                   "       [--case small|small_zstd|1MiB|24MiB|drops|playback ...]\n",
                   arg.c_str());
      return std::nullopt;
    }
  }
  return flags;
}

}  // namespace

int main(int argc, char** argv) {
  const std::optional<Flags> flags = parse(argc, argv);
  if (!flags) return 2;
  // A private domain: nothing else sees or disturbs these topics (`tidal play` inherits it).
  ::setenv("TIDAL_DOMAIN", fmt::format("bench-recorder-{}", ::getpid()).c_str(), 1);
  const fs::path pattern = flags->dir / "tidal-recorder-bench-XXXXXX";
  std::string folder_name = pattern.string();
  if (::mkdtemp(folder_name.data()) == nullptr) {
    std::fprintf(stderr, "recorder_bench: cannot create a folder in %s (--dir)\n",
                 flags->dir.c_str());
    return 1;
  }
  const fs::path folder = folder_name;
  const fs::path tidal = fs::read_symlink("/proc/self/exe").parent_path() / "tidal";
  const double throughput_s = flags->quick ? 0.3 : 3.0;
  const int throughput_rounds = flags->quick ? 1 : 3;
  const double drops_s = flags->quick ? 1.0 : 10.0;
  int failures = 0;
  const auto attempt = [&](const std::string& what, auto&& measure) {
    try {
      measure();
    } catch (const std::exception& error) {
      std::fprintf(stderr, "recorder_bench: %s: %s\n", what.c_str(), error.what());
      ++failures;
    }
  };
  if (!flags->json)
    fmt::print("{:<18} {:>12} {:>10} {:>10} {:>9}\n", "CASE", "MSGS/S", "MB/S", "RAW MB/S",
               "DROPPED");
  for (const Offer& offer : {Offer{"small"}, Offer{"small_zstd", {}, log::Compression::Zstd},
                             Offer{"1MiB", {32, 32, 85}}, Offer{"24MiB", {128, 128, 128}}})
    if (flags->runs(offer.name))
      attempt(offer.name, [&] {
        print_row(throughput(offer, folder, throughput_s, throughput_rounds), flags->json);
      });
  const std::vector<float> field = smooth_field(3 * 128 * 128 * 128);
  // Playback plays the digest recording: it needs the drops rows.
  if (flags->runs("drops") || flags->runs("playback"))
    attempt("drops", [&] {
      for (const Row& row : drops(recording::FieldMode::All, folder / "all.mcap", drops_s, field))
        print_row(row, flags->json);
      fs::remove(folder / "all.mcap");
      for (const Row& row :
           drops(recording::FieldMode::Digest, folder / "digest.mcap", drops_s, field))
        print_row(row, flags->json);
    });
  if (flags->runs("playback"))
    attempt("playback", [&] {
      print_row(play(tidal, folder / "digest.mcap", folder / "play.txt"), flags->json);
      print_row(sleep_floor(folder / "digest.mcap"), flags->json);
    });
  fs::remove_all(folder);
  return failures == 0 ? 0 : 1;
}
