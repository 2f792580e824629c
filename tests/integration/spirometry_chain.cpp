// The breathing chain as real processes on a private TIDAL_DOMAIN (issue 5, Done when):
// tidal-device-emulator → tidal-spirometry over Modbus RTU (a socat pty pair) or Modbus TCP
// (127.0.0.1) → tidal-model → this test, which checks every sample against the emulated trace
// and every field against a1·v + a2·v' + a3 at that sample's v and v'. Then the same under
// faults, and with the sim and file backends.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <numbers>
#include <string>
#include <thread>
#include <vector>

#include "base/clock.hpp"
#include "bus/subscriber.hpp"
#include "msg/motion_field.hpp"
#include "msg/surrogate_sample.hpp"
#include "services/spirometry/devices/file.hpp"
#include "services/spirometry/devices/sim.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"
#include "support/known_model.hpp"
#include "volume/patient.hpp"

// Built without TIDAL_MODBUS there is no emulator: the Modbus tests say so and skip.
#ifdef TIDAL_EMULATOR_EXE
constexpr bool kModbusBuilt = true;
#else
constexpr bool kModbusBuilt = false;
#define TIDAL_EMULATOR_EXE ""
#endif
constexpr const char* kNoModbus = "built without TIDAL_MODBUS: there is no tidal-device-emulator";
#define SKIP_WITHOUT_MODBUS() \
  if (!kModbusBuilt) GTEST_SKIP() << kNoModbus

namespace tidal::services::spirometry {
namespace {

using namespace std::chrono_literals;
using testing::ChildProcess;
using Sample = msg::SurrogateSample;

// Values a volume device gives before the derivative's window (9 by default) is full: they are
// not published (nothing is before the first good value).
constexpr int kUnsettled = 8;

constexpr std::uint32_t kFault =
    Sample::QUALITY_STALE | Sample::QUALITY_DEVICE_ERROR | Sample::QUALITY_OUT_OF_RANGE;

// The longest a test waits for what it needs to see; it needs seconds on an idle machine.
constexpr auto kPatience = std::chrono::milliseconds(60'000);

// A small model whose coefficients differ in every voxel and component.
volume::Geometry small_grid() {
  volume::Geometry g;
  g.size = {6, 5, 4};
  g.spacing_mm = {2.0, 2.5, 3.0};
  g.origin_mm = {-10.0, 4.0, 1.0};
  return g;
}
using testing::a1_at;
using testing::a2_at;
using testing::a3_at;

volume::PatientPackage small_patient() {
  volume::PatientPackage patient = testing::known_model_package(small_grid());
  patient.meta.phase_count = 10;
  patient.meta.volume_min_ml = 0;
  patient.meta.volume_max_ml = 800;
  patient.meta.flow_min_ml_s = -600;
  patient.meta.flow_max_ml_s = 600;
  patient.meta.provenance = "spirometry chain test";
  return patient;
}

// Everything the test read off the bus.
struct Observed {
  std::vector<Sample> samples;  // in order
  std::size_t fields = 0;

  // Good samples (no fault flag), all of them or those stamped after `after_ns`.
  std::size_t good(std::uint64_t after_ns = 0) const {
    std::size_t count = 0;
    for (const Sample& s : samples) count += !(s.quality & kFault) && s.header.stamp_ns > after_ns;
    return count;
  }
};

// When a test has seen enough: `good` good samples and `fields` fields (counts, not rates: how
// fast they come depends on the machine's load).
std::function<bool(const Observed&)> at_least(std::size_t good, std::size_t fields) {
  return [=](const Observed& seen) { return seen.good() >= good && seen.fields >= fields; };
}
// A sample stamped at or after `ns` (the emulator's clock, which schedules its faults, has
// passed that time) and `good` good samples stamped after it.
std::function<bool(const Observed&)> stamped_past(std::uint64_t ns, std::size_t good = 0) {
  return [=](const Observed& seen) {
    return !seen.samples.empty() && seen.samples.back().header.stamp_ns >= ns &&
           seen.good(ns) >= good;
  };
}
std::function<bool(const Observed&)> both(std::function<bool(const Observed&)> a,
                                          std::function<bool(const Observed&)> b) {
  return [=](const Observed& seen) { return a(seen) && b(seen); };
}
std::uint64_t after(std::uint64_t ns, double seconds) {
  return ns + std::uint64_t(seconds * 1e9);
}

class SpirometryChain : public testing::PrivateDomain {
 protected:
  void SetUp() override {
    PrivateDomain::SetUp();
    folder_ = std::filesystem::temp_directory_path() / fmt::format("tidal-spiro-{}", domain_);
    std::filesystem::remove_all(folder_);
    std::filesystem::create_directories(folder_);
    volume::write_patient(path("patient.vdb"), small_patient());
    write_trace();
    trace_ = read_trace(path("trace.csv"));
  }
  void TearDown() override {
    if (!HasFailure()) std::filesystem::remove_all(folder_);
    PrivateDomain::TearDown();
  }
  std::string path(const std::string& name) const { return (folder_ / name).string(); }
  void write(const std::string& name, const std::string& text) const {
    std::ofstream(folder_ / name) << text;
  }

  // 10 rows a second, 8 s, looping: 4 s breaths of 0 … 500 ml with a ripple, so that the rows'
  // values differ from their neighbours'. At 0.1 ml resolution, as the int16 ×0.1 map holds.
  void write_trace() const {
    std::string csv = "time_s,volume_ml\n";
    for (int k = 0; k < 80; ++k) {
      const double t = k * 0.1;
      const double v = 250 * (1 - std::cos(2 * std::numbers::pi * t / 4)) + (k * 7 % 11) * 1.3;
      csv += fmt::format("{:.1f},{:.1f}\n", t, v);
    }
    write("trace.csv", csv);
  }

  std::unique_ptr<ChildProcess> start(std::vector<std::string> args, const std::string& ready) {
    auto child = std::make_unique<ChildProcess>(args);
    while (auto line = child->read_line(20s))
      if (line->starts_with(ready)) return child;
    ADD_FAILURE() << args[0] << " did not print " << ready;
    return child;
  }
  std::unique_ptr<ChildProcess> start_model() {
    return start({TIDAL_MODEL_EXE, "--patient", path("patient.vdb"), "--threads", "1"},
                 "tidal-model: ready");
  }
  std::unique_ptr<ChildProcess> start_spirometry(const std::string& config) {
    return start({TIDAL_SPIROMETRY_EXE, "--config", path(config)}, "tidal-spirometry: ready");
  }

  // A socat pty pair: the emulator opens a, the service b. Tests skip where socat is absent.
  std::unique_ptr<ChildProcess> start_pty_pair() {
    auto socat = std::make_unique<ChildProcess>(
        std::vector<std::string>{"/usr/bin/socat", "-d", "-d", "pty,raw,echo=0,link=" + path("a"),
                                 "pty,raw,echo=0,link=" + path("b")});
    for (int i = 0;
         i < 200 && !(std::filesystem::exists(path("a")) && std::filesystem::exists(path("b")));
         ++i)
      std::this_thread::sleep_for(10ms);
    EXPECT_TRUE(std::filesystem::exists(path("b"))) << "socat made no pty pair";
    return socat;
  }

  // Reads /breathing/surrogate and /model/field until `enough` (or for at most kPatience, which
  // a test's own checks then report), checking every voxel of every field against eq. 2 from
  // the coefficients written above, at its sample's v and v'. `at_time` acts on the elapsed
  // time (kills a device, say); no check depends on that time.
  Observed observe(const std::function<bool(const Observed&)>& enough,
                   const std::function<void(std::chrono::milliseconds)>& at_time = {}) {
    bus::Subscriber<Sample> surrogates{"/breathing/surrogate"};
    bus::Subscriber<msg::MotionField> fields{"/model/field"};
    Observed seen;
    std::map<std::uint64_t, Sample> by_seq;
    const volume::Geometry g = small_grid();
    const auto start = std::chrono::steady_clock::now();
    const auto drain_samples = [&] {
      while (auto sample = surrogates.next()) {
        by_seq[sample->header.seq] = *sample;
        seen.samples.push_back(*sample);
      }
    };
    while (true) {
      const auto elapsed = std::chrono::duration_cast<std::chrono::milliseconds>(
          std::chrono::steady_clock::now() - start);
      if (elapsed > kPatience || enough(seen)) break;
      if (at_time) at_time(elapsed);
      drain_samples();
      while (auto field = fields.next()) {
        drain_samples();
        const auto found = by_seq.find(field->surrogate_seq);
        if (found == by_seq.end()) {
          ADD_FAILURE() << "field for surrogate sample " << field->surrogate_seq
                        << ", which never came";
          continue;
        }
        const Sample& sample = found->second;
        ++seen.fields;
        EXPECT_EQ(field->volume_ml, sample.volume_ml);
        EXPECT_EQ(field->flow_ml_s, sample.flow_ml_s);
        EXPECT_EQ(field->header.stamp_ns, sample.header.stamp_ns);
        if (field->displacement_mm.size() != std::size_t(3 * g.voxel_count())) {
          ADD_FAILURE() << "field of " << field->displacement_mm.size() << " values";
          continue;
        }
        std::size_t wrong = 0;
        for (int k = 0; k < g.size.z; ++k)
          for (int j = 0; j < g.size.y; ++j)
            for (int i = 0; i < g.size.x; ++i) {
              const glm::dvec3 u = glm::dvec3(a1_at(i, j, k)) * sample.volume_ml +
                                   glm::dvec3(a2_at(i, j, k)) * sample.flow_ml_s +
                                   glm::dvec3(a3_at(i, j, k));
              const float* got = field->displacement_mm.data() + 3 * g.index(i, j, k);
              for (int c = 0; c < 3; ++c)
                if (!(std::abs(got[c] - u[c]) <= 1e-4 * (1 + std::abs(u[c])))) ++wrong;
            }
        EXPECT_EQ(wrong, 0u) << "field of sample " << sample.header.seq
                             << " is not a1·v + a2·v' + a3 at v = " << sample.volume_ml
                             << ", v' = " << sample.flow_ml_s;
      }
      fields.wait(20ms);
    }
    drain_samples();
    return seen;
  }

  // Whether a good sample's v is the trace (calibrated, within the register's 0.1 ml
  // quantisation) at some row the emulator served around its stamp. The emulator's clock
  // starts at its "ready", at or a little before `emulator_ready_ns`.
  bool matches_trace(const Sample& sample, std::uint64_t emulator_ready_ns) const {
    const double t_s = (double(sample.header.stamp_ns) - double(emulator_ready_ns)) * 1e-9;
    for (double dt = -0.05; dt <= 0.5; dt += 0.01) {
      const std::size_t row = trace_.row_at(std::max(0.0, t_s + dt));
      if (std::abs(sample.volume_ml - trace_.volume_ml[row]) <= 0.05 + 1e-9) return true;
    }
    return false;
  }

  // Every sample: sequence numbers 1, 2, … in order, finite, from `source`; every good one
  // matches the trace. Returns how many were good.
  std::size_t check_samples(const Observed& seen, const std::string& source,
                            const std::function<std::uint64_t(const Sample&)>& ready_of) const {
    std::size_t good = 0, mismatches = 0;
    for (std::size_t n = 0; n < seen.samples.size(); ++n) {
      const Sample& s = seen.samples[n];
      if (n > 0) {
        EXPECT_EQ(s.header.seq, seen.samples[n - 1].header.seq + 1) << "a sample lost";
      }
      EXPECT_TRUE(std::isfinite(s.volume_ml) && std::isfinite(s.flow_ml_s) && std::isfinite(s.raw));
      EXPECT_EQ(s.source.view(), source);
      if (s.quality & kFault) continue;
      ++good;
      if (!matches_trace(s, ready_of(s)) && ++mismatches <= 5)
        ADD_FAILURE() << "good sample " << s.header.seq << " v = " << s.volume_ml
                      << " ml is not the trace near its stamp";
    }
    if (!seen.samples.empty()) {
      EXPECT_EQ(seen.samples.front().header.seq, 1u);
    }
    return good;
  }

  // Stops a service with SIGINT and expects a clean exit: it never died on the way.
  static void expect_clean_stop(ChildProcess& process) {
    process.signal(SIGINT);
    EXPECT_EQ(process.wait(), 0);
  }

  std::filesystem::path folder_;
  Trace trace_;
};

std::string rtu_config(const std::string& port, int timeout_ms = 100, int initial_ms = 100) {
  return fmt::format(R"([device]
backend = "modbus-rtu"
port = "{}"
baud = 115200
slave = 3
poll_hz = 50
timeout_ms = {}
[device.registers.volume]
address = 100
function = 4
type = "int16"
scale = 0.1
[reconnect]
initial_ms = {}
max_ms = 1000
)",
                     port, timeout_ms, initial_ms);
}

std::string tcp_config(int port) {
  return fmt::format(R"([device]
backend = "modbus-tcp"
host = "127.0.0.1"
port = {}
unit = 1
poll_hz = 50
timeout_ms = 100
[device.registers.volume]
address = 7
function = 3
type = "float32"
word_order = "little"
scale = 0.1
[reconnect]
initial_ms = 100
max_ms = 500
)",
                     port);
}

TEST_F(SpirometryChain, ModbusRtuOnAPtyPairReachesTheModelsFields) {
  SKIP_WITHOUT_MODBUS();
  if (!std::filesystem::exists("/usr/bin/socat"))
    GTEST_SKIP() << "needs socat for a pty pair (scripts/install-deps.sh installs it)";
  auto socat = start_pty_pair();
  write("station.toml", rtu_config(path("b")));
  auto emulator = start({TIDAL_EMULATOR_EXE, "modbus", "--rtu", path("a"), "--baud", "115200",
                         "--map", path("station.toml"), "--trace", path("trace.csv")},
                        "ready");
  const std::uint64_t ready_ns = realtime_ns();
  auto model = start_model();
  auto service = start_spirometry("station.toml");
  const Observed seen = observe(at_least(100, 100));
  const std::size_t good =
      check_samples(seen, "modbus-rtu", [&](const Sample&) { return ready_ns; });
  EXPECT_GE(good, 100u);
  EXPECT_GE(seen.fields, 100u);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

TEST_F(SpirometryChain, ModbusTcpReachesTheModelsFields) {
  SKIP_WITHOUT_MODBUS();
  auto emulator = std::make_unique<ChildProcess>(std::vector<std::string>{
      TIDAL_EMULATOR_EXE, "modbus", "--tcp", "0", "--address", "7", "--function", "3", "--type",
      "float32", "--word-order", "little", "--scale", "0.1", "--trace", path("trace.csv")});
  const auto port = emulator->value_of("port", 20s);
  ASSERT_TRUE(port);
  ASSERT_TRUE(emulator->wait_for_line("ready"));
  const std::uint64_t ready_ns = realtime_ns();
  write("station.toml", tcp_config(std::stoi(*port)));
  auto model = start_model();
  auto service = start_spirometry("station.toml");
  const Observed seen = observe(at_least(100, 100));
  const std::size_t good =
      check_samples(seen, "modbus-tcp", [&](const Sample&) { return ready_ns; });
  EXPECT_GE(good, 100u);
  EXPECT_GE(seen.fields, 100u);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

// A flow register (int32, input registers): the service integrates it into v and publishes
// it as v'. v' is the emulated flow (the trace's backward difference, 0.01 ml/s resolution);
// v follows the trace's volume up to the constant it started at.
TEST_F(SpirometryChain, ModbusFlowRegisterIsIntegratedIntoTheVolume) {
  SKIP_WITHOUT_MODBUS();
  auto emulator = std::make_unique<ChildProcess>(std::vector<std::string>{
      TIDAL_EMULATOR_EXE, "modbus", "--tcp", "0", "--address", "20", "--function", "4", "--type",
      "int32", "--scale", "0.01", "--quantity", "flow", "--trace", path("trace.csv")});
  const auto port = emulator->value_of("port", 20s);
  ASSERT_TRUE(port);
  ASSERT_TRUE(emulator->wait_for_line("ready"));
  const std::uint64_t ready_ns = realtime_ns();
  write("flow.toml", fmt::format(R"([device]
backend = "modbus-tcp"
port = {}
poll_hz = 50
timeout_ms = 100
[device.registers.flow]
address = 20
function = 4
type = "int32"
scale = 0.01
)",
                                 *port));
  auto model = start_model();
  auto service = start_spirometry("flow.toml");
  const Observed seen =
      observe(both(stamped_past(after(ready_ns, 5)), at_least(100, 0)));  // a 4 s breath
  const auto flow_at_row = [&](std::size_t row) {
    const std::size_t before = row == 0 ? trace_.time_s.size() - 1 : row - 1;
    const double dt = row == 0 ? 0.1 : trace_.time_s[row] - trace_.time_s[before];
    return row == 0 ? 0.0 : (trace_.volume_ml[row] - trace_.volume_ml[before]) / dt;
  };
  std::size_t good = 0, wrong_flow = 0;
  double v_min = 1e9, v_max = -1e9, t_first_s = 1e9, t_last_s = 0;
  for (const Sample& s : seen.samples) {
    if (s.quality & kFault) continue;
    ++good;
    const double t_s = (double(s.header.stamp_ns) - double(ready_ns)) * 1e-9;
    bool flow_matches = false;
    for (double dt = -0.05; dt <= 0.5 && !flow_matches; dt += 0.01)
      flow_matches = std::abs(s.flow_ml_s - flow_at_row(trace_.row_at(std::max(0.0, t_s + dt)))) <=
                     0.005 + 1e-9;
    if (!flow_matches && ++wrong_flow <= 5)
      ADD_FAILURE() << "good sample " << s.header.seq << " v' = " << s.flow_ml_s
                    << " ml/s is not the emulated flow near its stamp";
    v_min = std::min(v_min, s.volume_ml);
    v_max = std::max(v_max, s.volume_ml);
    t_first_s = std::min(t_first_s, t_s);
    t_last_s = std::max(t_last_s, t_s);
  }
  EXPECT_GE(good, 100u);
  // The integral spans what the trace's volume spans over the same time (a trough and a peak):
  // no gain error, no drift. The held rows make the integral lag a row, hence the margin.
  double trace_min = 1e9, trace_max = -1e9;
  for (double t = t_first_s - 0.1; t <= t_last_s; t += 0.01) {
    const double v = trace_.volume_ml[trace_.row_at(std::max(0.0, t))];
    trace_min = std::min(trace_min, v);
    trace_max = std::max(trace_max, v);
  }
  EXPECT_NEAR(v_max - v_min, trace_max - trace_min, 25) << "v does not follow the trace's volume";
  std::cerr << "flow register: v spans " << v_max - v_min << " ml, the trace "
            << trace_max - trace_min << " ml, over " << good << " samples\n";
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

// Silent, then answers 300 ms late (timeout 100 ms), then noise instead of answers. The
// back-off starts at 500 ms, above the delay: Modbus RTU has no transaction ids, so a late
// answer must have come and gone before the next request (docs/spirometry.md).
TEST_F(SpirometryChain, RtuFaultsAreFlaggedAndNoWrongValueIsPublished) {
  SKIP_WITHOUT_MODBUS();
  if (!std::filesystem::exists("/usr/bin/socat"))
    GTEST_SKIP() << "needs socat for a pty pair (scripts/install-deps.sh installs it)";
  auto socat = start_pty_pair();
  write("station.toml", rtu_config(path("b"), 100, 500));
  auto emulator =
      start({TIDAL_EMULATOR_EXE, "modbus", "--rtu", path("a"), "--map", path("station.toml"),
             "--trace", path("trace.csv"), "--fault", "silent@1.5s+1s", "--fault",
             "delay=300ms@4s+1.5s", "--fault", "garbage@7s+1s"},
            "ready");
  const std::uint64_t ready_ns = realtime_ns();
  auto model = start_model();
  auto service = start_spirometry("station.toml");
  // Until the emulator's clock is past the last fault and the second one's recovery window.
  const Observed seen = observe(stamped_past(after(ready_ns, 8.2)));
  check_samples(seen, "modbus-rtu", [&](const Sample&) { return ready_ns; });
  // Each fault shows as DEVICE_ERROR samples within it, and good samples follow it.
  const auto window_of = [&](const Sample& s) {
    return (double(s.header.stamp_ns) - double(ready_ns)) * 1e-9;
  };
  // Each fault the service was already polling for shows as DEVICE_ERROR samples within it,
  // and good samples come again before the next one (how soon depends on the back-off and on
  // how loaded the machine is: a service that started late may miss the first fault).
  const std::pair<double, double> faults[] = {{1.5, 2.5}, {4.0, 5.5}, {7.0, 8.0}};
  std::size_t checked = 0;
  for (std::size_t f = 0; f < std::size(faults); ++f) {
    const auto [from_s, to_s] = faults[f];
    std::size_t flagged = 0, good_after = 0, before = 0;
    for (const Sample& s : seen.samples) {
      const double t = window_of(s);
      if (t < from_s) ++before;
      if (t > from_s && t < to_s + 0.1 && (s.quality & Sample::QUALITY_DEVICE_ERROR)) ++flagged;
      if (f + 1 < std::size(faults) && t > to_s && t < faults[f + 1].first && !(s.quality & kFault))
        ++good_after;
    }
    if (before == 0) continue;
    ++checked;
    EXPECT_GE(flagged, 1u) << "fault at " << from_s << " s not flagged";
    if (f + 1 < std::size(faults)) {
      EXPECT_GE(good_after, 1u) << "no recovery after the fault at " << from_s << " s";
    }
  }
  EXPECT_GE(checked, 2u) << "the service started after the second fault";
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

TEST_F(SpirometryChain, TcpEmulatorKilledAndRestartedIsReconnected) {
  SKIP_WITHOUT_MODBUS();
  auto emulator = std::make_unique<ChildProcess>(std::vector<std::string>{
      TIDAL_EMULATOR_EXE, "modbus", "--tcp", "0", "--address", "7", "--function", "3", "--type",
      "float32", "--word-order", "little", "--scale", "0.1", "--trace", path("trace.csv"),
      "--fault", "garbage@1s+0.5s"});
  const auto port = emulator->value_of("port", 20s);
  ASSERT_TRUE(port);
  ASSERT_TRUE(emulator->wait_for_line("ready"));
  std::uint64_t first_ready_ns = realtime_ns(), second_ready_ns = UINT64_MAX;
  write("station.toml", tcp_config(std::stoi(*port)));
  auto model = start_model();
  auto service = start_spirometry("station.toml");
  std::unique_ptr<ChildProcess> restarted;
  std::uint64_t killed_ns = 0, restart_ns = UINT64_MAX;
  const auto recovered = [&](const Observed& seen) {
    return restarted && seen.good(second_ready_ns) >= 10;
  };
  const Observed seen = observe(recovered, [&](std::chrono::milliseconds t) {
    if (t > 2500ms && !killed_ns) {
      emulator->signal(SIGKILL);
      emulator->wait();
      killed_ns = realtime_ns();
    }
    if (t > 4000ms && !restarted) {
      restart_ns = realtime_ns();
      restarted = std::make_unique<ChildProcess>(
          std::vector<std::string>{TIDAL_EMULATOR_EXE, "modbus", "--tcp", *port, "--address", "7",
                                   "--function", "3", "--type", "float32", "--word-order", "little",
                                   "--scale", "0.1", "--trace", path("trace.csv")});
      EXPECT_TRUE(restarted->wait_for_line("ready"));
      second_ready_ns = realtime_ns();
    }
  });
  check_samples(seen, "modbus-tcp", [&](const Sample& s) {
    return s.header.stamp_ns >= killed_ns ? second_ready_ns : first_ready_ns;
  });
  std::size_t flagged_while_gone = 0, good_after = 0, good_while_gone = 0;
  for (const Sample& s : seen.samples) {
    const bool good = !(s.quality & kFault);
    if (s.header.stamp_ns > killed_ns && s.header.stamp_ns < restart_ns) {
      if (s.quality & Sample::QUALITY_DEVICE_ERROR) ++flagged_while_gone;
      if (good) ++good_while_gone;
    }
    if (s.header.stamp_ns > second_ready_ns && good) ++good_after;
  }
  EXPECT_GE(flagged_while_gone, 1u);
  EXPECT_EQ(good_while_gone, 0u);
  EXPECT_GE(good_after, 10u);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

TEST_F(SpirometryChain, RtuEmulatorKilledAndRestartedIsReconnected) {
  SKIP_WITHOUT_MODBUS();
  if (!std::filesystem::exists("/usr/bin/socat"))
    GTEST_SKIP() << "needs socat for a pty pair (scripts/install-deps.sh installs it)";
  auto socat = start_pty_pair();
  write("station.toml", rtu_config(path("b")));
  const std::vector<std::string> emulator_args = {
      TIDAL_EMULATOR_EXE,   "modbus",  "--rtu",          path("a"), "--map",
      path("station.toml"), "--trace", path("trace.csv")};
  auto emulator = start(emulator_args, "ready");
  std::uint64_t first_ready_ns = realtime_ns(), second_ready_ns = UINT64_MAX, killed_ns = 0,
                restart_ns = UINT64_MAX;
  auto model = start_model();
  auto service = start_spirometry("station.toml");
  std::unique_ptr<ChildProcess> restarted;
  const auto recovered = [&](const Observed& seen) {
    return restarted && seen.good(second_ready_ns) >= 10;
  };
  const Observed seen = observe(recovered, [&](std::chrono::milliseconds t) {
    if (t > 2000ms && !killed_ns) {
      emulator->signal(SIGKILL);
      emulator->wait();
      killed_ns = realtime_ns();
    }
    if (t > 3500ms && !restarted) {
      restart_ns = realtime_ns();
      restarted = start(emulator_args, "ready");
      second_ready_ns = realtime_ns();
    }
  });
  // After the kill only the second emulator can have answered; its clock started between
  // restart_ns and second_ready_ns.
  check_samples(seen, "modbus-rtu", [&](const Sample& s) {
    return s.header.stamp_ns >= killed_ns ? second_ready_ns : first_ready_ns;
  });
  std::size_t flagged_while_gone = 0, good_while_gone = 0, good_after = 0;
  for (const Sample& s : seen.samples) {
    const bool good = !(s.quality & kFault);
    if (s.header.stamp_ns > killed_ns && s.header.stamp_ns < restart_ns) {
      if (s.quality & Sample::QUALITY_DEVICE_ERROR) ++flagged_while_gone;
      if (good) ++good_while_gone;
    }
    if (s.header.stamp_ns > second_ready_ns && good) ++good_after;
  }
  EXPECT_GE(flagged_while_gone, 1u);
  EXPECT_EQ(good_while_gone, 0u);
  EXPECT_GE(good_after, 10u);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

// The TCP device unplugged: the emulator closes the connection and nobody listens for 1.5 s.
TEST_F(SpirometryChain, TcpDisconnectIsFlaggedAndReconnected) {
  SKIP_WITHOUT_MODBUS();
  auto emulator = std::make_unique<ChildProcess>(std::vector<std::string>{
      TIDAL_EMULATOR_EXE, "modbus", "--tcp", "0", "--address", "7", "--function", "3", "--type",
      "float32", "--word-order", "little", "--scale", "0.1", "--trace", path("trace.csv"),
      "--fault", "disconnect@1.5s+1.5s"});
  const auto port = emulator->value_of("port", 20s);
  ASSERT_TRUE(port);
  ASSERT_TRUE(emulator->wait_for_line("ready"));
  const std::uint64_t ready_ns = realtime_ns();
  write("station.toml", tcp_config(std::stoi(*port)));
  auto model = start_model();
  auto service = start_spirometry("station.toml");
  const Observed seen = observe(stamped_past(after(ready_ns, 3.8), 10));
  check_samples(seen, "modbus-tcp", [&](const Sample&) { return ready_ns; });
  std::size_t flagged = 0, good_within = 0, good_after = 0;
  for (const Sample& s : seen.samples) {
    const double t_s = (double(s.header.stamp_ns) - double(ready_ns)) * 1e-9;
    const bool good = !(s.quality & kFault);
    if (t_s > 1.6 && t_s < 2.9) {
      if (s.quality & Sample::QUALITY_DEVICE_ERROR) ++flagged;
      if (good) ++good_within;
    }
    if (t_s > 3.8 && good) ++good_after;
  }
  EXPECT_GE(flagged, 1u);
  EXPECT_EQ(good_within, 0u);
  EXPECT_GE(good_after, 10u);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

TEST_F(SpirometryChain, SimBackendDrivesTheChainDeterministically) {
  write("sim.toml", "[device]\nbackend = \"sim\"\nseed = 11\nrate_hz = 50\nnoise_ml = 3\n");
  auto model = start_model();
  auto service = start_spirometry("sim.toml");
  const Observed seen = observe(at_least(75, 75));
  // The good samples' raw values are the generator's sequence, whatever the timing.
  SimSettings settings;
  settings.seed = 11;
  settings.noise_ml = 3;
  SimGenerator generator(settings);
  for (int k = 0; k < kUnsettled; ++k) generator.next();
  std::size_t good = 0;
  for (const Sample& s : seen.samples) {
    EXPECT_EQ(s.source.view(), "sim");
    if (s.quality & kFault) continue;
    ++good;
    EXPECT_EQ(s.raw, generator.next()) << "sample " << s.header.seq;
    EXPECT_EQ(s.volume_ml, s.raw);  // no drift correction, identity calibration
  }
  EXPECT_GE(good, 75u);
  EXPECT_GE(seen.fields, 75u);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

TEST_F(SpirometryChain, FileBackendReplaysTheTraceRowByRow) {
  write("file.toml", "[device]\nbackend = \"file\"\npath = \"trace.csv\"\nloop = true\n");
  auto model = start_model();
  auto service = start_spirometry("file.toml");
  const Observed seen = observe(at_least(20, 20));
  std::size_t row = kUnsettled, good = 0;
  for (const Sample& s : seen.samples) {
    EXPECT_EQ(s.source.view(), "file");
    if (s.quality & kFault) continue;
    EXPECT_EQ(s.volume_ml, trace_.volume_ml[row]) << "sample " << s.header.seq;
    row = (row + 1) % trace_.volume_ml.size();
    ++good;
  }
  EXPECT_GE(good, 20u);
  EXPECT_GE(seen.fields, 20u);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

// The hid backend's recorded reports and the v4l2 backend's synthetic marker through the same
// chain, with the calibration from [device] scale and offset.
TEST_F(SpirometryChain, HidRecordingDrivesTheChain) {
  std::string recording = "# int16 little-endian volume [ml], no report id\n";
  std::vector<double> volumes;
  for (int k = 0; k < 200; ++k) {
    const int v = int(std::lround(250 * (1 - std::cos(2 * std::numbers::pi * k * 0.02 / 4))));
    volumes.push_back(v * 2.0 - 10);
    recording += fmt::format("{:.1f} {:02x} {:02x}\n", k * 20.0, v & 0xff, (v >> 8) & 0xff);
  }
  write("reports.txt", recording);
  write("hid.toml", R"([device]
backend = "hid"
recording = "reports.txt"
vendor_id = 0x16c0
product_id = 0x0486
byte_offset = 0
type = "int16"
report_size_bytes = 2
rate_hz = 50
scale = 2.0
offset = -10.0
)");
  auto model = start_model();
  auto service = start_spirometry("hid.toml");
  const Observed seen = observe(at_least(60, 60));
  std::size_t good = 0;
  for (const Sample& s : seen.samples) {
    EXPECT_EQ(s.source.view(), "hid");
    if (s.quality & kFault) continue;
    ASSERT_LT(kUnsettled + good, volumes.size());
    EXPECT_EQ(s.volume_ml, volumes[kUnsettled + good]) << "report " << kUnsettled + good;
    ++good;
  }
  EXPECT_GE(good, 60u);
  EXPECT_GE(seen.fields, 60u);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

TEST_F(SpirometryChain, V4l2SyntheticMarkerDrivesTheChain) {
  // 320×240: the synthetic marker rests at y = 149.5 px and rises 60 px; -500/60 ml a pixel.
  write("camera.toml", R"([device]
backend = "v4l2"
synthetic = true
width = 320
height = 240
pixel_format = "grey"
fps = 30
scale = -8.333333
offset = 1245.83
)");
  auto model = start_model();
  auto service = start_spirometry("camera.toml");
  // 80 frames after the unsettled ones: 2.9 s of the marker's clock (frame index / 30 fps).
  const Observed seen = observe(at_least(80, 80));
  std::size_t good = 0;
  double lowest = 1e9, highest = -1e9;
  for (const Sample& s : seen.samples) {
    EXPECT_EQ(s.source.view(), "v4l2");
    if (s.quality & kFault) continue;
    ++good;
    lowest = std::min(lowest, s.volume_ml);
    highest = std::max(highest, s.volume_ml);
  }
  EXPECT_GE(good, 80u);
  EXPECT_GE(seen.fields, 80u);
  EXPECT_GT(lowest, -20);  // 2.9 s of a 4 s breath from end-expiration: 0 … 500 ml, ±noise
  EXPECT_LT(highest, 520);
  EXPECT_GT(highest - lowest, 400);
  expect_clean_stop(*service);
  expect_clean_stop(*model);
}

// `tidal-spirometry … 2>&1 | head -1`: the reader of its log goes away after the first line,
// then a device fault makes it log more. It goes on publishing, then stops cleanly.
TEST_F(SpirometryChain, GoesOnWhenTheReaderOfItsLogGoesAway) {
  SKIP_WITHOUT_MODBUS();
  auto emulator = std::make_unique<ChildProcess>(std::vector<std::string>{
      TIDAL_EMULATOR_EXE, "modbus", "--tcp", "0", "--address", "7", "--function", "3", "--type",
      "float32", "--word-order", "little", "--scale", "0.1", "--trace", path("trace.csv"),
      "--fault", "disconnect@1s+1s"});
  const auto port = emulator->value_of("port", 20s);
  ASSERT_TRUE(port);
  ASSERT_TRUE(emulator->wait_for_line("ready"));
  write("station.toml", tcp_config(std::stoi(*port)));
  bus::Subscriber<Sample> surrogates{"/breathing/surrogate"};
  ChildProcess service({TIDAL_SPIROMETRY_EXE, "--config", path("station.toml")},
                       ChildProcess::Stderr::IntoStdout);
  ASSERT_TRUE(service.read_line());
  service.close_output();
  // Faults from 1 s to 2 s log lines to nobody; good samples after them show it lives.
  std::size_t flagged = 0, good_after = 0;
  const auto until = std::chrono::steady_clock::now() + 4s;
  while (std::chrono::steady_clock::now() < until) {
    while (auto sample = surrogates.next()) {
      if (sample->quality & Sample::QUALITY_DEVICE_ERROR)
        ++flagged;
      else if (flagged > 0 && !(sample->quality & kFault))
        ++good_after;
    }
    surrogates.wait(50ms);
  }
  EXPECT_GT(flagged, 0u) << "no fault was flagged";
  EXPECT_GT(good_after, 20u) << "tidal-spirometry stopped with its log's reader";
  expect_clean_stop(service);
}

// The stop line counts the published samples by their flags: as many STALE and good ones as a
// reader saw from the first sample on.
TEST_F(SpirometryChain, StopLineCountsThePublishedSamplesByTheirFlags) {
  SKIP_WITHOUT_MODBUS();
  auto emulator = std::make_unique<ChildProcess>(std::vector<std::string>{
      TIDAL_EMULATOR_EXE, "modbus", "--tcp", "0", "--address", "7", "--function", "3", "--type",
      "float32", "--word-order", "little", "--scale", "0.1", "--trace", path("trace.csv"),
      "--fault", "disconnect@1s+1s"});
  const auto port = emulator->value_of("port", 20s);
  ASSERT_TRUE(port);
  ASSERT_TRUE(emulator->wait_for_line("ready"));
  write("station.toml", tcp_config(std::stoi(*port)));
  bus::Subscriber<Sample> surrogates{"/breathing/surrogate"};
  ChildProcess service({TIDAL_SPIROMETRY_EXE, "--config", path("station.toml")},
                       ChildProcess::Stderr::IntoStdout);
  std::uint64_t published = 0, good = 0, stale = 0, out_of_range = 0;
  const auto count = [&] {
    while (auto sample = surrogates.next()) {
      ++published;
      if ((sample->quality & ~Sample::QUALITY_DRIFT_CORRECTED) == 0) ++good;
      if (sample->quality & Sample::QUALITY_STALE) ++stale;
      if (sample->quality & Sample::QUALITY_OUT_OF_RANGE) ++out_of_range;
    }
  };
  const auto until = std::chrono::steady_clock::now() + 3500ms;
  while (std::chrono::steady_clock::now() < until) {
    count();
    surrogates.wait(50ms);
  }
  service.signal(SIGINT);
  const std::string output = service.read_all(20s);
  EXPECT_EQ(service.wait(), 0);
  count();
  EXPECT_EQ(surrogates.missed(), 0u);
  EXPECT_GT(stale, 10u) << "the fault made no STALE samples";
  EXPECT_TRUE(testing::contains(
      output, fmt::format("stopped after {} samples ({} good, {} stale, {} out of range)",
                          published, good, stale, out_of_range)))
      << output;
}

// Flags that were served as something else (--tcp 70000 as port 4464) or taken as NaN.
TEST_F(SpirometryChain, EmulatorRefusesNonsenseFlagsNamingThem) {
  SKIP_WITHOUT_MODBUS();
  const std::pair<std::vector<std::string>, std::string> cases[] = {
      {{"--tcp", "70000"}, "--tcp"},
      {{"--tcp", "-1"}, "--tcp"},
      {{"--tcp", "0", "--slave", "300"}, "--slave"},
      {{"--rtu", path("a"), "--slave", "0"}, "--slave"},
      {{"--tcp", "0", "--scale", "nan"}, "--scale"},
      {{"--tcp", "0", "--scale", "0"}, "--scale"},
      {{"--tcp", "0", "--offset", "inf"}, "--offset"},
      {{"--tcp", "0", "--function", "5"}, "--function"},
      {{"--tcp", "0", "--address", "70000"}, "--address"},
      {{"--rtu", path("a"), "--baud", "0"}, "--baud"},
  };
  for (const auto& [flags, flag] : cases) {
    std::vector<std::string> args = {TIDAL_EMULATOR_EXE, "modbus", "--trace", path("trace.csv")};
    args.insert(args.end(), flags.begin(), flags.end());
    const testing::Result result = testing::run(args, 5s);
    EXPECT_EQ(result.exit_code, 2) << flags[0] << " " << flags[1] << ": " << result.output;
    EXPECT_TRUE(testing::contains(result.output, flag + ":")) << result.output;
  }
}

// An emulator whose output nobody reads any more (its launcher went away) still serves.
TEST_F(SpirometryChain, EmulatorGoesOnWhenTheReaderOfItsOutputGoesAway) {
  SKIP_WITHOUT_MODBUS();
  ChildProcess emulator({TIDAL_EMULATOR_EXE, "modbus", "--tcp", "0", "--trace", path("trace.csv")});
  emulator.close_output();  // before it prints port= and ready
  EXPECT_FALSE(emulator.wait_for(1s)) << "tidal-device-emulator died writing to nobody";
  emulator.signal(SIGINT);
  EXPECT_EQ(emulator.wait(), 0);
}

TEST_F(SpirometryChain, AnInvalidDomainIsRefusedNamingTheVariable) {
  write("sim.toml", "[device]\nbackend = \"sim\"\n");
  ::setenv("TIDAL_DOMAIN", "x y", 1);
  const testing::Result result =
      testing::run({TIDAL_SPIROMETRY_EXE, "--config", path("sim.toml")}, 10s);
  ::setenv("TIDAL_DOMAIN", domain_.c_str(), 1);
  EXPECT_EQ(result.exit_code, 1) << result.output;
  EXPECT_TRUE(testing::contains(result.output, "TIDAL_DOMAIN is 'x y'")) << result.output;
}

TEST_F(SpirometryChain, BadConfigurationExits1NamingFileLineAndKey) {
  write("bad.toml", "[device]\nbackend = \"modbus-tcp\"\n[device.registers.volume]\nadress = 3\n");
  const testing::Result result = testing::run({TIDAL_SPIROMETRY_EXE, "--config", path("bad.toml")});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_TRUE(testing::contains(result.output, path("bad.toml") + ":4:1: [device.registers.volume] "
                                                                  "key \"adress\" is unknown"))
      << result.output;
  SKIP_WITHOUT_MODBUS();
  const testing::Result usage = testing::run({TIDAL_EMULATOR_EXE, "modbus", "--tcp", "0", "--trace",
                                              path("trace.csv"), "--fault", "loud@1s+1s"});
  EXPECT_EQ(usage.exit_code, 2);
  EXPECT_TRUE(testing::contains(usage.output, "unknown kind \"loud\"")) << usage.output;
}

}  // namespace
}  // namespace tidal::services::spirometry
