// haptic_loop: tidal-haptics' 1 kHz loop (ARCHITECTURE §5) as a station runs it, beside the
// machine's floor measured in the same seconds. Per scheduling (normal, SCHED_FIFO 80) and per
// load, the real tidal-haptics runs a scripted hand in and out of a patient's liver and writes
// every tick's start and compute time (`--timings`), while a thread of this program at the same
// scheduling sleeps to absolute 1 ms deadlines and does nothing else (the floor). Loads:
//
//   alone    tidal-haptics on one field this program published (no other station process)
//   model    + tidal-spirometry (sim, 50 Hz) and tidal-model publishing a field per sample
//   station  + tidal record --all (fields as digests) and tidal-render (offscreen, side-by-side
//            2×256², one llvmpipe thread), as the demo station starts them
//
// The other processes run as station.sh starts them (normal priority) in every row: only the
// haptic loop and the floor change scheduling.
#include <fmt/format.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "base/clock.hpp"
#include "base/percentile.hpp"
#include "base/thread_team.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "motion/phantom.hpp"
#include "msg/motion_field.hpp"
#include "support/child_process.hpp"
#include "volume/patient.hpp"

namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;
using tidal::testing::ChildProcess;

constexpr int kPriority = 80;         // tidal-haptics' default realtime_priority
constexpr std::size_t kWarmUp = 200;  // first ticks (attach, page faults) are not counted
constexpr std::uint64_t kPeriodNs = 1'000'000;
constexpr double kLateUs = 2000;       // "a period over 2 ms" (issue 11's budget)
constexpr double kHoldVolumeMl = 300;  // the field `alone` holds

// A patient of n³ voxels over 256 mm: a body box with a liver in it, and a breathing model
// moving it up to 16 mm superior (+z) and 3 mm posterior over 0 … 800 ml.
tidal::volume::PatientPackage make_package(int n) {
  tidal::volume::Geometry grid;
  grid.size = {n, n, n};
  grid.spacing_mm = glm::dvec3(256.0 / n);
  grid.origin_mm = glm::dvec3(-128.0 + 128.0 / n);
  tidal::volume::PatientPackage patient;
  patient.ct = tidal::volume::Image(grid, -1000.0f);
  patient.labels = tidal::volume::Labels(grid);
  patient.a1.emplace(grid);
  patient.a2.emplace(grid);
  patient.a3.emplace(grid);
  using tidal::motion::Tissue;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const glm::dvec3 p = grid.to_xyz({i, j, k});
        const bool body = std::abs(p.x) < 100 && std::abs(p.y) < 90 && std::abs(p.z) < 110;
        const bool liver = p.x > -80 && p.x < 20 && p.y > -40 && p.y < 60 && std::abs(p.z) < 50;
        const Tissue tissue = liver ? Tissue::liver : body ? Tissue::body : Tissue::background;
        patient.labels.at(i, j, k) = std::int32_t(tissue);
        patient.ct.at(i, j, k) = liver ? 60.0f : body ? 30.0f : -1000.0f;
        patient.a1->at(i, j, k) = {float(0.001 * p.x / 128), 0.004f, float(0.02 * (1 + p.y / 256))};
        patient.a2->at(i, j, k) = {0.0f, 0.0f, 0.002f};
      }
  patient.meta.volume_max_ml = 800;
  patient.meta.flow_min_ml_s = -600;
  patient.meta.flow_max_ml_s = 900;
  patient.meta.phase_count = 14;
  patient.meta.provenance = "bench/haptic_loop";
  return patient;
}

// The field at kHoldVolumeMl, flow 0, published once for the `alone` rows (latched).
std::unique_ptr<tidal::bus::Publisher<tidal::msg::MotionField>> publish_hold(
    const tidal::volume::PatientPackage& patient) {
  const tidal::volume::Geometry& g = patient.ct.geometry;
  const std::size_t values = 3 * g.voxel_count();
  auto fields = std::make_unique<tidal::bus::Publisher<tidal::msg::MotionField>>(
      "/model/field", tidal::bus::PublisherOptions{.slots = 3, .trailing_capacity = values});
  auto field = fields->loan();
  field->header = {tidal::realtime_ns(), 1};
  for (int a = 0; a < 3; ++a) {
    field->size[std::size_t(a)] = std::uint32_t(g.size[a]);
    field->spacing_mm[std::size_t(a)] = g.spacing_mm[a];
    field->origin_mm[std::size_t(a)] = g.origin_mm[a];
  }
  field->direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  if (!field->displacement_mm.resize(values)) throw std::runtime_error("field slot too small");
  float* u = field->displacement_mm.data();
  for (std::size_t v = 0; v < g.voxel_count(); ++v) {
    const glm::vec3 d = patient.a1->voxels[v] * float(kHoldVolumeMl) + patient.a3->voxels[v];
    u[3 * v] = d.x;
    u[3 * v + 1] = d.y;
    u[3 * v + 2] = d.z;
  }
  fields->publish(std::move(field));
  return fields;
}

// The scripted trainee: in through the skin into the liver at 40 mm/s, held 2 s, out, again.
std::string haptics_config(bool realtime, int spin_us) {
  return fmt::format(
      "patient = \"patient.vdb\"\nrealtime_priority = {}\nspin_us = {}\n"
      "[device]\nbackend = \"sim\"\n"
      "start_mm = [-30, -120, 0]\nloop = true\n"
      "[[device.move]]\nto_mm = [-30, -10, 0]\nspeed_mm_s = 40\npause_s = 2\n"
      "[[device.move]]\nto_mm = [-30, -120, 0]\nspeed_mm_s = 40\npause_s = 0.5\n"
      "[needle]\ndirection = [0, 1, 0]\n",
      realtime ? kPriority : 0, spin_us);
}

constexpr std::string_view kSpirometryConfig =
    "[device]\nbackend = \"sim\"\nrate_hz = 50\ntidal_volume_ml = 500\nperiod_s = 4\n";

struct Row {
  std::string load;  // alone, model, station
  bool realtime = false;
  bool floor = false;  // the bare loop, not tidal-haptics
  std::size_t ticks = 0;
  double p50_us = 0, p99_us = 0, p999_us = 0, max_us = 0, late_percent = 0;
  std::optional<double> compute_p99_us;  // tidal-haptics only
  double fields_per_s = 0;               // fields tidal-haptics could borrow, during the run
};

// Period statistics of tick starts (ns), the first kWarmUp ticks left out.
Row periods(std::span<const std::uint64_t> starts) {
  if (starts.size() < kWarmUp + 100)
    throw std::runtime_error(fmt::format("only {} ticks measured", starts.size()));
  std::vector<double> us;
  for (std::size_t t = kWarmUp + 1; t < starts.size(); ++t)
    us.push_back(double(starts[t] - starts[t - 1]) * 1e-3);
  Row row;
  row.ticks = us.size();
  row.p50_us = tidal::percentile(us, 0.5);
  row.p99_us = tidal::percentile(us, 0.99);
  row.p999_us = tidal::percentile(us, 0.999);
  row.max_us = *std::max_element(us.begin(), us.end());
  const auto late = std::count_if(us.begin(), us.end(), [](double p) { return p > kLateUs; });
  row.late_percent = 100.0 * double(late) / double(us.size());
  return row;
}

// The floor: tidal-haptics' sleep to absolute 1 ms deadlines (clock_nanosleep, then its spin)
// and nothing else, with its rule for a tick a whole period late (start again from now).
// Returns each wake-up.
std::vector<std::uint64_t> bare_loop(bool realtime, double seconds, std::uint64_t spin_ns,
                                     const std::atomic<bool>& stop) {
  if (realtime) {
    if (const std::string problem = tidal::set_realtime_priority(kPriority); !problem.empty())
      throw std::runtime_error("the floor: " + problem);
  }
  std::vector<std::uint64_t> starts(std::size_t(seconds * 1100) + 1000);  // touched: no faults
  std::size_t count = 0;
  std::uint64_t deadline = tidal::monotonic_ns();
  while (!stop.load(std::memory_order_relaxed) && count < starts.size()) {
    deadline += kPeriodNs;
    const std::uint64_t start = tidal::sleep_until_ns(deadline, spin_ns);
    if (start > deadline + kPeriodNs) deadline = start;
    starts[count++] = start;
  }
  starts.resize(count);
  return starts;
}

// A station process started and ready (its first stdout line says so); killed if it is left.
std::unique_ptr<ChildProcess> start(std::vector<std::string> argv, std::string_view ready) {
  const std::string name = fs::path(argv[0]).filename().string();
  auto child = std::make_unique<ChildProcess>(std::move(argv));
  const std::optional<std::string> line = child->read_line(60s);
  if (!line || line->find(ready) == std::string::npos)
    throw std::runtime_error(fmt::format("{} did not start (see its error above)", name));
  return child;
}

void stop(std::unique_ptr<ChildProcess>& child, std::string_view name) {
  if (!child) return;
  child->signal(SIGINT);
  const std::optional<int> code = child->wait_for(30s);
  if (!code) child->signal(SIGKILL);
  child.reset();
  if (code != 0) throw std::runtime_error(fmt::format("{} did not stop cleanly", name));
}

struct Setup {
  fs::path folder, bin;
  double seconds = 30;
  int spin_us = 0;  // tidal-haptics' spin_us, and the floor's
  const tidal::volume::PatientPackage* patient = nullptr;
};

std::vector<std::uint64_t> read_timings(const fs::path& file, std::vector<double>& compute_us) {
  std::ifstream in(file);
  std::string line;
  std::getline(in, line);  // start_ns,compute_ns
  std::vector<std::uint64_t> starts;
  while (std::getline(in, line)) {
    const std::size_t comma = line.find(',');
    starts.push_back(std::stoull(line.substr(0, comma)));
    compute_us.push_back(std::stod(line.substr(comma + 1)) * 1e-3);
  }
  return starts;
}

// One load at one scheduling: tidal-haptics' row and the floor's.
std::pair<Row, Row> measure(const Setup& setup, std::string_view load, bool realtime) {
  const fs::path& dir = setup.folder;
  std::unique_ptr<tidal::bus::Publisher<tidal::msg::MotionField>> hold;
  std::unique_ptr<ChildProcess> spirometry, model, recorder, render, haptics;
  if (load == "alone") {
    hold = publish_hold(*setup.patient);
  } else {
    model =
        start({(setup.bin / "tidal-model").string(), "--patient", (dir / "patient.vdb").string()},
              "ready");
    spirometry = start(
        {(setup.bin / "tidal-spirometry").string(), "--config", (dir / "spirometry.toml").string()},
        "ready");
  }
  if (load == "station") {
    fs::remove(dir / "station.mcap");  // the last station row's
    fs::remove_all(dir / "frames");
    recorder = start(
        {(setup.bin / "tidal").string(), "record", "--all", "-o", (dir / "station.mcap").string()},
        "recording to");
    if (fs::exists(setup.bin / "tidal-render"))  // a build without GL has none
      render = start({(setup.bin / "tidal-render").string(), "--patient",
                      (dir / "patient.vdb").string(), "--offscreen", "--frames", "1000000", "--out",
                      (dir / "frames").string(), "--stereo", "side-by-side", "--size", "256x256"},
                     "tidal-render: ready");
  }
  const fs::path config = dir / "haptics.toml";
  std::ofstream(config) << haptics_config(realtime, setup.spin_us);
  const fs::path timings = dir / "timings.csv";
  haptics = start({(setup.bin / "tidal-haptics").string(), "--config", config.string(), "--timings",
                   timings.string()},
                  "tidal-haptics: ready");

  tidal::bus::Subscriber<tidal::msg::MotionField> fields{"/model/field"};
  const auto field_seq = [&fields]() -> std::uint64_t {
    const auto field = fields.latest();  // given back at once
    return field ? field->header.seq : 0;
  };
  std::this_thread::sleep_for(500ms);  // fields flowing, the hand on its way
  const std::uint64_t first_field = field_seq();
  std::atomic<bool> done{false};
  std::vector<std::uint64_t> floor_starts;
  std::string floor_error;
  std::thread floor([&] {
    try {
      floor_starts = bare_loop(realtime, setup.seconds, std::uint64_t(setup.spin_us) * 1000u, done);
    } catch (const std::exception& error) {
      floor_error = error.what();
    }
  });
  std::this_thread::sleep_for(std::chrono::duration<double>(setup.seconds));
  done = true;
  floor.join();
  const double fields_per_s = double(field_seq() - first_field) / setup.seconds;
  stop(haptics, "tidal-haptics");
  stop(recorder, "tidal record");
  stop(render, "tidal-render");
  stop(spirometry, "tidal-spirometry");
  stop(model, "tidal-model");
  if (!floor_error.empty()) throw std::runtime_error(floor_error);

  std::vector<double> compute_us;
  std::vector<std::uint64_t> starts = read_timings(timings, compute_us);
  if (floor_starts.empty()) throw std::runtime_error("the floor measured nothing");
  // The same seconds as the floor (one clock for all processes): its first to its last tick.
  std::size_t kept = 0;
  for (std::size_t t = 0; t < starts.size(); ++t)
    if (starts[t] >= floor_starts.front() && starts[t] <= floor_starts.back()) {
      starts[kept] = starts[t];
      compute_us[kept++] = compute_us[t];
    }
  starts.resize(kept);
  compute_us.resize(kept);
  Row loop = periods(starts);
  compute_us.erase(compute_us.begin(), compute_us.begin() + long(kWarmUp));
  loop.compute_p99_us = tidal::percentile(compute_us, 0.99);
  Row bare = periods(floor_starts);
  for (Row* row : {&loop, &bare}) {
    row->load = std::string(load);
    row->realtime = realtime;
    row->fields_per_s = fields_per_s;
  }
  bare.floor = true;
  return {loop, bare};
}

void print_json(const Row& r, int spin_us) {
  fmt::print(
      "{{\"case\":\"{}\",\"scheduling\":\"{}\",\"spin_us\":{},\"loop\":\"{}\",\"ticks\":{},"
      "\"period_p50_us\":{:.1f},\"period_p99_us\":{:.1f},\"period_p999_us\":{:.1f},"
      "\"period_max_us\":{:.1f},\"over_2ms_percent\":{:.3f},\"compute_p99_us\":{},"
      "\"fields_per_s\":{:.1f}}}\n",
      r.load, r.realtime ? "fifo" : "normal", spin_us, r.floor ? "floor" : "haptics", r.ticks,
      r.p50_us, r.p99_us, r.p999_us, r.max_us, r.late_percent,
      r.compute_p99_us ? fmt::format("{:.1f}", *r.compute_p99_us) : "null", r.fields_per_s);
}

void print_header() {
  fmt::print(
      "{:>8} {:>10} {:>8} | {:>7} {:>7} {:>8} {:>8} {:>7} {:>10} | {:>7} {:>8} {:>8} "
      "{:>7}\n",
      "case", "scheduling", "fields/s", "p50 µs", "p99 µs", "p99.9 µs", "max µs", ">2ms %",
      "compute p99", "floor p99", "p99.9", "max", ">2ms %");
}

void print_table_row(const Row& loop, const Row& bare) {
  fmt::print(
      "{:>8} {:>10} {:>8.1f} | {:>7.0f} {:>7.0f} {:>8.0f} {:>8.0f} {:>7.3f} {:>10.1f} | "
      "{:>9.0f} {:>8.0f} {:>8.0f} {:>7.3f}\n",
      loop.load, loop.realtime ? "fifo" : "normal", loop.fields_per_s, loop.p50_us, loop.p99_us,
      loop.p999_us, loop.max_us, loop.late_percent, *loop.compute_p99_us, bare.p99_us, bare.p999_us,
      bare.max_us, bare.late_percent);
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false;
  Setup setup;
  int grid = 128;
  std::vector<bool> schedulings{false, true};  // normal, then SCHED_FIFO
  const char* usage =
      "usage: haptic_loop [--json] [--quick] [--seconds S] [--grid N] "
      "[--scheduling normal|fifo|both] [--spin-us US]\n";
  for (int a = 1; a < argc; ++a) {
    const std::string_view arg = argv[a];
    if (arg == "--json") {
      json = true;
    } else if (arg == "--quick") {
      setup.seconds = 3;
      grid = 48;
    } else if (arg == "--seconds" && a + 1 < argc) {
      setup.seconds = std::clamp(std::atof(argv[++a]), 1.0, 3000.0);
    } else if (arg == "--spin-us" && a + 1 < argc) {
      setup.spin_us = std::clamp(std::atoi(argv[++a]), 0, 900);
    } else if (arg == "--grid" && a + 1 < argc) {
      grid = std::clamp(std::atoi(argv[++a]), 16, 512);
    } else if (arg == "--scheduling" && a + 1 < argc) {
      const std::string_view which = argv[++a];
      if (which != "normal" && which != "fifo" && which != "both") {
        std::fprintf(stderr, "haptic_loop: --scheduling is normal, fifo or both\n");
        return 2;
      }
      schedulings =
          which == "both" ? std::vector<bool>{false, true} : std::vector<bool>{which == "fifo"};
    } else {
      std::fputs(usage, stderr);
      return 2;
    }
  }
  // SCHED_FIFO rows need the permission a station needs; without it, say so and skip them.
  if (std::find(schedulings.begin(), schedulings.end(), true) != schedulings.end()) {
    if (const std::string problem = tidal::realtime_priority_refused(kPriority); !problem.empty()) {
      std::fprintf(stderr, "haptic_loop: no SCHED_FIFO rows: %s\n", problem.c_str());
      std::erase(schedulings, true);
    }
  }
  ::mlockall(MCL_CURRENT | MCL_FUTURE);  // the floor's pages, as tidal-haptics locks its own
  ::setenv("LP_NUM_THREADS", "1", 1);    // tidal-render's llvmpipe, as the demo station has it

  // Its own domain and scratch folder, so that a running station is not disturbed.
  const std::string domain = fmt::format("bench-haptic-{}", ::getpid());
  ::setenv("TIDAL_DOMAIN", domain.c_str(), 1);
  setup.folder = fs::temp_directory_path() / domain;
  setup.bin = fs::read_symlink("/proc/self/exe").parent_path();
  fs::create_directories(setup.folder);
  int failures = 0;
  try {
    const tidal::volume::PatientPackage patient = make_package(grid);
    tidal::volume::write_patient(setup.folder / "patient.vdb", patient);
    std::ofstream(setup.folder / "spirometry.toml") << kSpirometryConfig;
    setup.patient = &patient;
    if (!json) {
      fmt::print(
          "{}³ patient, {:.0f} s per row, spin {} µs; floor: a bare loop with the same sleep "
          "beside it\n",
          grid, setup.seconds, setup.spin_us);
      print_header();
    }
    for (bool realtime : schedulings)
      for (std::string_view load : {"alone", "model", "station"}) {
        try {
          const auto [loop, bare] = measure(setup, load, realtime);
          if (json) {
            print_json(loop, setup.spin_us);
            print_json(bare, setup.spin_us);
          } else {
            print_table_row(loop, bare);
          }
          std::fflush(stdout);
        } catch (const std::exception& error) {
          std::fprintf(stderr, "haptic_loop: %s/%s: %s\n", std::string(load).c_str(),
                       realtime ? "fifo" : "normal", error.what());
          ++failures;
        }
      }
  } catch (const std::exception& error) {
    std::fprintf(stderr, "haptic_loop: %s\n", error.what());
    ++failures;
  }
  fs::remove_all(setup.folder);
  return failures == 0 ? 0 : 1;
}
