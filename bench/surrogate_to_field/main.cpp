// surrogate_to_field: the station's first hop end to end (ARCHITECTURE §5: surrogate sample →
// field published ≤ 5 ms at 128³). Three processes per grid: this one publishes
// SurrogateSamples stamped with CLOCK_REALTIME, the real tidal-model evaluates each into
// /model/field, and a forked reader wakes on the field and holds it. Per sample it reports
// stamp → the field's publish (the bus's publish_ns) and stamp → the reader holding it.
//
// Samples are sent one at a time, the next only after the reader has had the previous one and
// a pause has passed (a 50 Hz surrogate), so each latency is one sample's, not a queue's.
//
// Each grid is measured twice, side by side: at normal scheduling, and as a station would run
// it, with tidal-model at SCHED_FIFO 50 (`--realtime-priority 50`) and the reader at 45, so
// that other work on the machine (builds, here) waits instead of the field; the publishing
// thread here, standing in for tidal-spirometry, then runs at SCHED_FIFO 40.
#include <fmt/format.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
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
#include "motion/regression_model.hpp"
#include "msg/motion_field.hpp"
#include "msg/surrogate_sample.hpp"
#include "volume/patient.hpp"

extern char** environ;

namespace {

using namespace std::chrono_literals;
using tidal::realtime_ns;
namespace fs = std::filesystem;
using tidal::percentile;

constexpr int kWarmUp = 5;  // first samples (page faults, thread start-up) are not counted
constexpr int kMaxSamples = 4096;

// Shared with the forked reader (MAP_SHARED, anonymous).
struct Shared {
  std::atomic<int> reader_ready{0};
  std::atomic<int> received{0};
  double publish_ms[kMaxSamples];
  double reader_ms[kMaxSamples];
};

// A patient package of n³ voxels with smooth coefficients, as `tidal model fit` writes one.
tidal::volume::PatientPackage make_package(int n) {
  tidal::volume::Geometry grid;
  grid.size = {n, n, n};
  grid.spacing_mm = glm::dvec3(256.0 / n);
  tidal::volume::PatientPackage patient;
  patient.ct = tidal::volume::Image(grid, -1000.0f);
  patient.labels = tidal::volume::Labels(grid);
  patient.a1.emplace(grid);
  patient.a2.emplace(grid);
  patient.a3.emplace(grid);
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const float x = float(i) / n, y = float(j) / n, z = float(k) / n;
        patient.a1->at(i, j, k) = {0.001f * x, 0.002f * y, 0.03f * z};
        patient.a2->at(i, j, k) = {0.0001f * y, 0.0002f * z, 0.003f * x};
        patient.a3->at(i, j, k) = {x - 0.5f, y - 0.5f, z - 0.5f};
      }
  patient.meta.volume_max_ml = 800;
  patient.meta.flow_min_ml_s = -600;
  patient.meta.flow_max_ml_s = 900;
  patient.meta.phase_count = 14;
  patient.meta.provenance = "bench/surrogate_to_field";
  return patient;
}

// As a station would set them: the spirometry service that stamps and publishes the sample
// (this process), the model service, the reader (haptics or the renderer).
constexpr int kPublisherPriority = 40, kServicePriority = 50, kReaderPriority = 45;

// The reader process: holds every field once, records when, then lets it go.
[[noreturn]] void run_reader(Shared& shared, int samples, bool realtime) {
  if (realtime && !tidal::set_realtime_priority(kReaderPriority).empty()) _exit(3);
  tidal::bus::Subscriber<tidal::msg::MotionField> fields{"/model/field"};
  shared.reader_ready = 1;
  int got = 0;
  while (got < samples) {
    // Timeouts are normal while tidal-model loads a large package; the parent gives up on it.
    if (fields.wait(1s) == tidal::bus::WaitResult::Error) _exit(1);
    while (auto field = fields.next()) {
      const std::uint64_t held_ns = realtime_ns();
      if (got < kMaxSamples) {
        shared.reader_ms[got] = double(held_ns - field->header.stamp_ns) / 1e6;
        shared.publish_ms[got] = double(field.publish_ns() - field->header.stamp_ns) / 1e6;
      }
      shared.received.store(++got);
    }
  }
  _exit(0);
}

// Stops a child process when the measurement ends, also when it ends in an exception, so
// that no tidal-model (and no segment of its) outlives the benchmark.
struct ChildGuard {
  pid_t pid = 0;
  int stop_signal = SIGINT;
  ChildGuard(pid_t child, int signal) : pid(child), stop_signal(signal) {}
  ChildGuard(const ChildGuard&) = delete;
  ChildGuard& operator=(const ChildGuard&) = delete;
  ~ChildGuard() { stop(); }
  void stop() {
    if (pid <= 0) return;
    ::kill(pid, stop_signal);
    ::waitpid(pid, nullptr, 0);
    pid = 0;
  }
};

struct Row {
  int grid;
  bool realtime;
  bool alone = false;  // the floor: the evaluation alone in this process, no bus
  double publish_p50, publish_p99, reader_p50, reader_p99, reader_max;
};

Row measure(int n, bool realtime, int samples, const fs::path& model_exe, const fs::path& folder) {
  const fs::path patient = folder / fmt::format("patient-{}.vdb", n);
  if (!fs::exists(patient)) tidal::volume::write_patient(patient, make_package(n));

  auto* shared = static_cast<Shared*>(
      ::mmap(nullptr, sizeof(Shared), PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0));
  if (shared == MAP_FAILED) throw std::runtime_error("mmap failed");
  new (shared) Shared();
  const int total = samples + kWarmUp;
  const pid_t reader = ::fork();
  if (reader == 0) run_reader(*shared, total, realtime);
  ChildGuard reader_guard(reader, SIGKILL);
  while (shared->reader_ready == 0) std::this_thread::sleep_for(1ms);

  int out[2];
  if (::pipe(out) != 0) throw std::runtime_error("pipe failed");
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
  posix_spawn_file_actions_addclose(&actions, out[0]);
  std::string exe = model_exe.string(), patient_arg = patient.string();
  std::string priority = std::to_string(realtime ? kServicePriority : 0);
  std::vector<char*> argv{exe.data(),
                          const_cast<char*>("--patient"),
                          patient_arg.data(),
                          const_cast<char*>("--threads"),
                          const_cast<char*>("2"),
                          const_cast<char*>("--realtime-priority"),
                          priority.data(),
                          nullptr};
  pid_t service = 0;
  if (::posix_spawn(&service, exe.c_str(), &actions, nullptr, argv.data(), environ) != 0)
    throw std::runtime_error(fmt::format("cannot start {}", exe));
  posix_spawn_file_actions_destroy(&actions);
  ChildGuard service_guard(service, SIGINT);
  ::close(out[1]);
  // Its one stdout line says its topics exist and the model is loaded.
  char line[512];
  FILE* service_out = ::fdopen(out[0], "r");
  if (std::fgets(line, sizeof line, service_out) == nullptr ||
      std::string_view(line).find("ready") == std::string_view::npos)
    throw std::runtime_error(fmt::format("{} did not start (see its error above)", exe));

  tidal::bus::Publisher<tidal::msg::SurrogateSample> surrogate{"/breathing/surrogate"};
  // Between its stamp and its publish the sample must not wait for a core either.
  if (realtime) tidal::set_realtime_priority(kPublisherPriority);
  for (int s = 0; s < total; ++s) {
    tidal::msg::SurrogateSample sample;
    sample.header.seq = std::uint64_t(s + 1);
    sample.volume_ml = 400 + 300 * std::sin(0.3 * s);
    sample.flow_ml_s = 470 * std::cos(0.3 * s);
    sample.source = "bench";
    sample.header.stamp_ns = realtime_ns();
    surrogate.publish(sample);
    const auto deadline = std::chrono::steady_clock::now() + 5s;
    while (shared->received.load() <= s) {
      if (std::chrono::steady_clock::now() > deadline)
        throw std::runtime_error(fmt::format("no field for sample {} at {}³", s + 1, n));
      std::this_thread::sleep_for(200us);  // the harness's pacing, not part of the measured path
    }
    std::this_thread::sleep_for(20ms);
  }

  if (realtime) {
    sched_param normal{};
    ::pthread_setschedparam(::pthread_self(), SCHED_OTHER, &normal);
  }
  service_guard.stop();
  reader_guard.stop();  // it has had every field: its results are in `shared`
  std::fclose(service_out);

  std::vector<double> publish(shared->publish_ms + kWarmUp, shared->publish_ms + total),
      held(shared->reader_ms + kWarmUp, shared->reader_ms + total);
  ::munmap(shared, sizeof(Shared));
  return {n,
          realtime,
          false,
          percentile(publish, 0.5),
          percentile(publish, 0.99),
          percentile(held, 0.5),
          percentile(held, 0.99),
          *std::max_element(held.begin(), held.end())};
}

// The floor under the station's numbers, from the same run: the same evaluation on the same
// team of threads and scheduling, after the same 20 ms pause, in this process with no bus and
// no other process. On a virtual machine whose cores sleep between samples, this alone shows
// the tail that the host adds to any work done after a pause.
Row measure_alone(int n, bool realtime, int samples) {
  const tidal::volume::PatientPackage package = make_package(n);
  const auto model = tidal::motion::RegressionModel::from_fields(
      *package.a1, *package.a2, *package.a3,
      {package.meta.volume_min_ml, package.meta.volume_max_ml, package.meta.flow_min_ml_s,
       package.meta.flow_max_ml_s});
  std::vector<double> evaluate_ms;
  std::thread run([&] {
    if (realtime) tidal::set_realtime_priority(kServicePriority);
    tidal::ThreadTeam team({2, realtime ? kServicePriority : 0});
    std::vector<float> out(3 * model.voxel_count(), 0.0f);  // touched, as the service's slots
    for (int s = 0; s < samples + kWarmUp; ++s) {
      std::this_thread::sleep_for(20ms);
      const auto start = std::chrono::steady_clock::now();
      if (model.evaluate_into({400 + 300 * std::sin(0.3 * s), 470 * std::cos(0.3 * s)}, out,
                              team) != tidal::motion::EvaluateStatus::ok)
        std::abort();  // sized right: anything else is a bug here
      if (s >= kWarmUp)
        evaluate_ms.push_back(
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count());
    }
  });
  run.join();
  const double p50 = percentile(evaluate_ms, 0.5), p99 = percentile(evaluate_ms, 0.99);
  return {n,   realtime, true, p50,
          p99, p50,      p99,  *std::max_element(evaluate_ms.begin(), evaluate_ms.end())};
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false;
  int samples = 500;
  std::vector<bool> schedulings{false, true};  // normal, then SCHED_FIFO
  std::vector<int> grids;
  for (int a = 1; a < argc; ++a) {
    const std::string_view arg = argv[a];
    if (arg == "--json") {
      json = true;
    } else if (arg == "--quick") {
      samples = 50;
    } else if (arg == "--samples" && a + 1 < argc) {
      samples = std::clamp(std::atoi(argv[++a]), 1, kMaxSamples - kWarmUp);
    } else if (arg == "--grid" && a + 1 < argc) {
      grids.push_back(std::atoi(argv[++a]));
    } else if (arg == "--scheduling" && a + 1 < argc) {
      const std::string_view which = argv[++a];
      if (which != "normal" && which != "fifo" && which != "both") {
        std::fprintf(stderr, "surrogate_to_field: --scheduling is normal, fifo or both\n");
        return 2;
      }
      schedulings =
          which == "both" ? std::vector<bool>{false, true} : std::vector<bool>{which == "fifo"};
    } else {
      std::fprintf(stderr,
                   "usage: surrogate_to_field [--json] [--quick] [--samples N] [--grid N]... "
                   "[--scheduling normal|fifo|both]\n");
      return 2;
    }
  }
  // Real-time rows need the permission a station would need; without it, say so and skip them.
  if (std::find(schedulings.begin(), schedulings.end(), true) != schedulings.end()) {
    if (const std::string problem = tidal::realtime_priority_refused(kReaderPriority);
        !problem.empty()) {
      std::fprintf(stderr, "surrogate_to_field: no SCHED_FIFO rows: %s\n", problem.c_str());
      std::erase(schedulings, true);
    }
  }
  if (grids.empty()) grids = {64, 128, 256};

  // Its own domain and scratch folder, so that a running station is not disturbed.
  const std::string domain = fmt::format("bench-s2f-{}", ::getpid());
  ::setenv("TIDAL_DOMAIN", domain.c_str(), 1);
  const fs::path folder = fs::temp_directory_path() / domain;
  fs::create_directories(folder);
  const fs::path model_exe = fs::read_symlink("/proc/self/exe").parent_path() / "tidal-model";

  if (!json)
    fmt::print("{:>6} {:>10} {:>17} {:>9} {:>16} {:>16} {:>15} {:>15} {:>13}\n", "grid",
               "scheduling", "path", "field MiB", "→ publish p50 ms", "→ publish p99 ms",
               "→ reader p50 ms", "→ reader p99 ms", "reader max ms");
  int failures = 0;
  for (int n : grids)
    for (bool realtime : schedulings)
      for (bool alone : {false, true}) {
        try {
          const Row r = alone ? measure_alone(n, realtime, samples)
                              : measure(n, realtime, samples, model_exe, folder);
          const char* scheduling = r.realtime ? "fifo" : "normal";
          const char* path = r.alone ? "evaluation alone" : "station";
          if (json)
            fmt::print(
                "{{\"grid\":{},\"p50_ms\":{:.3f},\"p99_ms\":{:.3f},\"scheduling\":\"{}\","
                "\"path\":\"{}\",\"publish_p50_ms\":{:.3f},\"publish_p99_ms\":{:.3f},"
                "\"max_ms\":{:.3f}}}\n",
                r.grid, r.reader_p50, r.reader_p99, scheduling,
                r.alone ? "evaluation_alone" : "station", r.publish_p50, r.publish_p99,
                r.reader_max);
          else if (r.alone)
            fmt::print("{:>6} {:>10} {:>17} {:>9.1f} {:>16} {:>16} {:>15.3f} {:>15.3f} {:>13.3f}\n",
                       r.grid, scheduling, path, 12.0 * n * n * n / (1 << 20), "", "", r.reader_p50,
                       r.reader_p99, r.reader_max);
          else
            fmt::print(
                "{:>6} {:>10} {:>17} {:>9.1f} {:>16.3f} {:>16.3f} {:>15.3f} {:>15.3f} {:>13.3f}\n",
                r.grid, scheduling, path, 12.0 * n * n * n / (1 << 20), r.publish_p50,
                r.publish_p99, r.reader_p50, r.reader_p99, r.reader_max);
          std::fflush(stdout);
        } catch (const std::exception& error) {
          std::fprintf(stderr, "surrogate_to_field: %s\n", error.what());
          ++failures;
        }
      }
  fs::remove_all(folder);
  return failures == 0 ? 0 : 1;
}
