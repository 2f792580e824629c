// tidal-haptics as a real process on a private TIDAL_DOMAIN: a scripted hand (sim backend)
// pushes the needle into the phantom's liver while this test publishes the phantom's true
// motion fields on /model/field. Every value is checked against what the test computes by
// itself: the label at x + u(x) from the very field a NeedleState names, with a trilinear
// written here; forces against the tissue table's defaults.
#include <gtest/gtest.h>
#include <unistd.h>

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>
#include <vector>

#include "base/clock.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "haptic/tissue.hpp"
#include "motion/phantom.hpp"
#include "msg/device_state.hpp"
#include "msg/haptics_stats.hpp"
#include "msg/motion_field.hpp"
#include "msg/needle_state.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/child_process.hpp"
#include "support/domain.hpp"
#include "volume/patient.hpp"

namespace tidal {
namespace {

using namespace std::chrono_literals;
using msg::NeedleState;
using testing::ChildProcess;

// 5 mm voxels over the phantom's trunk: CT, labels and fields on the same grid.
volume::Geometry trunk_grid() {
  volume::Geometry g;
  g.size = {72, 52, 66};
  g.spacing_mm = glm::dvec3(5);
  g.origin_mm = {-177.5, -127.5, -162.5};
  return g;
}

// The insertion line: anterior abdominal wall into the right liver lobe, along +y (posterior):
// air to y ≈ -113, body to y ≈ -66, liver beyond (motion/phantom.hpp's patient 1).
constexpr double kLineX = -60, kLineZ = -60;

struct Field {
  std::vector<float> values;  // 3 per voxel, i fastest
};

// u at a point by trilinear interpolation written out here (axis-aligned grid), border clamped.
glm::dvec3 u_at(const Field& field, const volume::Geometry& g, const glm::dvec3& xyz) {
  double p[3];
  int lower[3];
  double w[3];
  for (int a = 0; a < 3; ++a) {
    p[a] = std::clamp((xyz[a] - g.origin_mm[a]) / g.spacing_mm[a], 0.0, double(g.size[a] - 1));
    lower[a] = std::min(int(std::floor(p[a])), g.size[a] - 2);
    w[a] = p[a] - lower[a];
  }
  glm::dvec3 u(0.0);
  for (int corner = 0; corner < 8; ++corner) {
    const int i = lower[0] + (corner & 1), j = lower[1] + ((corner >> 1) & 1),
              k = lower[2] + ((corner >> 2) & 1);
    const double weight = ((corner & 1) ? w[0] : 1 - w[0]) *
                          (((corner >> 1) & 1) ? w[1] : 1 - w[1]) *
                          (((corner >> 2) & 1) ? w[2] : 1 - w[2]);
    const std::size_t at = 3 * ((std::size_t(k) * g.size.y + j) * g.size.x + i);
    for (int c = 0; c < 3; ++c) u[c] += weight * field.values[at + c];
  }
  return u;
}

class HapticsLoop : public testing::PrivateDomain {
 protected:
  void SetUp() override {
    PrivateDomain::SetUp();
    folder_ = std::filesystem::temp_directory_path() /
              fmt::format("tidal-haptics-{}-{}", ::getpid(), domain_);
    std::filesystem::create_directories(folder_);
    patient_ = motion::Patient::from_seed(1);
    phantom_ = std::make_unique<motion::Phantom>(
        patient_, trunk_grid(), motion::BreathingState{patient_.breathing.tidal_volume_ml, 0});
    motion::Phantom::Frame reference = phantom_->frame(phantom_->reference(), 1);
    package_.ct = std::move(reference.ct);
    package_.labels = std::move(reference.labels);
    volume::write_patient(folder_ / "patient.vdb", package_);
  }
  void TearDown() override {
    fields_.reset();
    std::filesystem::remove_all(folder_);
    PrivateDomain::TearDown();
  }

  // The phantom's true field at volume v (flow 0), on the trunk grid.
  Field field_at(double volume_ml) {
    const volume::DisplacementField u = phantom_->field({volume_ml, 0}, 1);
    Field field;
    for (const glm::vec3& d : u.voxels) field.values.insert(field.values.end(), {d.x, d.y, d.z});
    return field;
  }
  // Publishes `field` on /model/field; returns its seq (remembered for the label check).
  std::uint64_t publish(const Field& field) {
    if (!fields_)
      fields_ = std::make_unique<bus::Publisher<msg::MotionField>>(
          "/model/field",
          bus::PublisherOptions{.slots = 8, .trailing_capacity = field.values.size()});
    auto loan = fields_->loan();
    const volume::Geometry g = trunk_grid();
    loan->header.seq = fields_->published() + 1;
    for (int a = 0; a < 3; ++a) {
      loan->size[a] = std::uint32_t(g.size[a]);
      loan->spacing_mm[a] = g.spacing_mm[a];
      loan->origin_mm[a] = g.origin_mm[a];
    }
    loan->direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    EXPECT_TRUE(loan->displacement_mm.resize(field.values.size()));
    std::copy(field.values.begin(), field.values.end(), loan->displacement_mm.data());
    const std::uint64_t seq = loan->header.seq;
    fields_->publish(std::move(loan));
    published_[seq] = &field;
    return seq;
  }

  // A sim configuration: the hand waits at y = -125 for `wait_s`, then each (y, speed, pause).
  std::string config(double wait_s, const std::vector<std::array<double, 3>>& moves) {
    std::string text = fmt::format(
        "patient = \"patient.vdb\"\nfield_stale_ms = 100\n[device]\nbackend = \"sim\"\n"
        "start_mm = [{0}, -125, {1}]\n[[device.move]]\nto_mm = [{0}, -125, {1}]\n"
        "pause_s = {2}\n",
        kLineX, kLineZ, wait_s);
    for (const auto& [y, speed, pause] : moves)
      text += fmt::format("[[device.move]]\nto_mm = [{}, {}, {}]\nspeed_mm_s = {}\npause_s = {}\n",
                          kLineX, y, kLineZ, speed, pause);
    text += "[needle]\ndirection = [0, 1, 0]\nramp_s = 0.2\n";
    std::ofstream(folder_ / "haptics.toml") << text;
    return (folder_ / "haptics.toml").string();
  }

  std::unique_ptr<ChildProcess> start_haptics(const std::string& config_path) {
    auto child = std::make_unique<ChildProcess>(
        std::vector<std::string>{TIDAL_HAPTICS_EXE, "--config", config_path});
    EXPECT_TRUE(child->read_line(30s).value_or("").starts_with("tidal-haptics: ready"));
    return child;
  }

  // Appends NeedleStates to `seen`, in order, until `enough(seen)` or 60 s; none may be missed.
  void read_needle(bus::Subscriber<NeedleState>& needles, std::vector<NeedleState>& seen,
                   const std::function<bool(const std::vector<NeedleState>&)>& enough,
                   const std::function<void()>& meanwhile = {}) {
    const std::uint64_t missed_before = needles.missed();
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (std::chrono::steady_clock::now() < deadline && !enough(seen)) {
      while (auto sample = needles.next()) seen.push_back(*sample);
      if (meanwhile) meanwhile();
      needles.wait(5ms);
    }
    EXPECT_TRUE(enough(seen)) << "not within 60 s";
    EXPECT_EQ(needles.missed(), missed_before);
  }

  static double lateral_n(const NeedleState& s) {
    const glm::dvec3 f(s.force_n[0], s.force_n[1], s.force_n[2]);
    const glm::dvec3 d(s.direction[0], s.direction[1], s.direction[2]);
    return glm::length(f - d * glm::dot(f, d));
  }

  std::filesystem::path folder_;
  motion::Patient patient_;
  std::unique_ptr<motion::Phantom> phantom_;
  volume::PatientPackage package_;
  std::unique_ptr<bus::Publisher<msg::MotionField>> fields_;
  std::map<std::uint64_t, const Field*> published_;
};

TEST_F(HapticsLoop, InsertionIntoTheLiverFeelsSkinThenCapsuleAndFriction) {
  const Field hold = field_at(300);  // a breath-hold half way: u is far from zero
  publish(hold);
  bus::Subscriber<NeedleState> needles{"/haptics/needle"};
  // In to y = -40 (26 mm past the liver's surface) at 25 mm/s, then back out of the skin.
  auto haptics = start_haptics(config(0.8, {{-40, 25, 0.3}, {-125, 25, 5}}));
  bool went_in = false;
  std::vector<NeedleState> seen;
  read_needle(needles, seen, [&](const auto& seen) {
    went_in = went_in || (!seen.empty() && seen.back().tip_patient_mm[1] >= -40.01);
    return went_in && seen.back().tip_patient_mm[1] <= -124.99;
  });
  haptics->signal(SIGINT);
  EXPECT_EQ(haptics->wait(), 0);
  ASSERT_GT(seen.size(), 4000u);

  // Every tick in order, and what the tip touches is what this test finds at x + u(x).
  const volume::Geometry g = trunk_grid();
  const haptic::TissueTable tissues = haptic::default_tissues();
  for (std::size_t i = 0; i < seen.size(); ++i) {
    const NeedleState& s = seen[i];
    if (i > 0) {
      ASSERT_EQ(s.header.seq, seen[i - 1].header.seq + 1);
    }
    ASSERT_TRUE(published_.count(s.field_seq)) << "field_seq " << s.field_seq;
    const glm::dvec3 x(s.tip_patient_mm[0], s.tip_patient_mm[1], s.tip_patient_mm[2]);
    const glm::dvec3 in_reference = x + u_at(*published_.at(s.field_seq), g, x);
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(s.tip_mm[c], in_reference[c], 1e-4);
    const glm::ivec3 ijk = glm::ivec3(glm::round((in_reference - g.origin_mm) / g.spacing_mm));
    const std::int32_t label =
        g.contains(ijk.x, ijk.y, ijk.z) ? package_.labels.at(ijk.x, ijk.y, ijk.z) : 0;
    ASSERT_EQ(s.tissue_label, label) << "at tick " << s.header.seq;
    EXPECT_EQ(s.flags & NeedleState::FLAG_NO_FIELD, 0u);
  }

  // The force along the needle: rise at the skin, drop at its puncture, rise at the capsule,
  // drop at its puncture, friction growing with depth, reversed on retraction.
  struct Surface {
    double peak_n = 0;
    std::size_t puncture = 0;
  };
  std::vector<Surface> surfaces;
  for (std::size_t i = 1; i < seen.size(); ++i) {
    if (seen[i].phase == NeedleState::PHASE_TOUCHING &&
        seen[i - 1].phase != NeedleState::PHASE_TOUCHING)
      surfaces.push_back({});
    if (seen[i].phase == NeedleState::PHASE_TOUCHING)
      surfaces.back().peak_n = std::max(surfaces.back().peak_n, -seen[i].axial_force_n);
    if (seen[i].phase == NeedleState::PHASE_PUNCTURED && !surfaces.empty() &&
        surfaces.back().puncture == 0)
      surfaces.back().puncture = i;
  }
  ASSERT_EQ(surfaces.size(), 2u) << "skin and liver capsule";
  const double skin = tissues.at(1).puncture_force_n, capsule = tissues.at(4).puncture_force_n;
  EXPECT_NEAR(surfaces[0].peak_n, skin, 0.1);
  EXPECT_GT(surfaces[1].peak_n, capsule);  // the capsule's force plus the body's shaft friction
  EXPECT_LT(surfaces[1].peak_n, capsule + 0.6);
  for (const Surface& surface : surfaces) {
    ASSERT_GT(surface.puncture, 0u);
    EXPECT_LT(-seen[surface.puncture + 5].axial_force_n, surface.peak_n - 0.4) << "no drop";
  }
  EXPECT_EQ(seen[surfaces[0].puncture].tissue_label, std::int32_t(motion::Tissue::body));
  EXPECT_EQ(seen[surfaces[1].puncture].tissue_label, std::int32_t(motion::Tissue::liver));
  // Advancing in the liver after the capsule: the resistance grows with depth (friction).
  std::size_t deepest = surfaces[1].puncture;  // where the hand stops, before its pause
  while (deepest + 1 < seen.size() && seen[deepest].tip_patient_mm[1] < -40.001) ++deepest;
  const std::size_t settled = surfaces[1].puncture + 200;  // 5 mm on
  ASSERT_LT(settled + 100, deepest);
  EXPECT_GT(-seen[deepest - 20].axial_force_n, -seen[settled].axial_force_n + 0.1);
  // Backing out: friction pulls the needle in (+), and less as less shaft is inside.
  std::vector<double> out;
  for (std::size_t i = deepest; i < seen.size(); ++i)
    if (seen[i].phase == NeedleState::PHASE_RETRACTING && seen[i].layers > 0)
      out.push_back(seen[i].axial_force_n);
  ASSERT_GT(out.size(), 500u);
  EXPECT_GT(out[100], 0.1);
  EXPECT_GT(out[100], out[out.size() - 100]);
  EXPECT_EQ(seen.back().phase, NeedleState::PHASE_OUTSIDE);
}

TEST_F(HapticsLoop, HeldNeedleFeelsTheBreathingSidewaysAndNothingInABreathHold) {
  const double hold_ml = 300;
  const Field hold = field_at(hold_ml);
  const std::vector<double> breath_ml = {0, 150, 450, 600};
  std::vector<Field> breath;
  for (double v : breath_ml) breath.push_back(field_at(v));
  publish(hold);
  bus::Subscriber<NeedleState> needles{"/haptics/needle"};
  auto haptics = start_haptics(config(0.3, {{-50, 30, 600}}));  // in, then held
  std::vector<NeedleState> seen;
  read_needle(needles, seen, [](const auto& seen) {
    return seen.size() > 500 && seen.back().tip_patient_mm[1] >= -50 &&
           seen[seen.size() - 300].tip_patient_mm[1] >= -50;
  });
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back().phase, NeedleState::PHASE_INSERTED);
  EXPECT_EQ(seen.back().tissue_label, std::int32_t(motion::Tissue::liver));
  EXPECT_LT(lateral_n(seen.back()), 0.05) << "held in the breath-hold it was inserted in";

  // Breathing: each state for 300 ticks; the lateral force by the field each tick used.
  std::map<std::uint64_t, double> volume_of_seq;
  std::map<double, std::vector<double>> lateral_by_volume;
  for (int round = 0; round < 2; ++round)
    for (std::size_t b = 0; b < breath.size(); ++b) {
      volume_of_seq[publish(breath[b])] = breath_ml[b];
      const std::size_t from = seen.size();
      read_needle(needles, seen, [&](const auto& s) { return s.size() >= from + 300; });
      for (std::size_t i = from + 20; i < seen.size(); ++i)  // past the speed filter
        if (volume_of_seq.count(seen[i].field_seq))
          lateral_by_volume[volume_of_seq.at(seen[i].field_seq)].push_back(lateral_n(seen[i]));
    }
  volume_of_seq[publish(hold)] = hold_ml;  // a breath-hold again, where it went in
  const std::size_t from = seen.size();
  read_needle(needles, seen, [&](const auto& s) { return s.size() >= from + 300; });
  haptics->signal(SIGINT);
  EXPECT_EQ(haptics->wait(), 0);
  const auto mean = [](const std::vector<double>& v) {
    double sum = 0;
    for (double x : v) sum += x;
    return v.empty() ? -1 : sum / double(v.size());
  };
  // Further from the held state, more force; the deep breaths well above a tenth of a newton.
  EXPECT_GT(mean(lateral_by_volume[0]), mean(lateral_by_volume[150]));
  EXPECT_GT(mean(lateral_by_volume[150]), 0.1);
  EXPECT_GT(mean(lateral_by_volume[600]), mean(lateral_by_volume[450]));
  EXPECT_GT(mean(lateral_by_volume[450]), 0.1);
  EXPECT_LT(lateral_n(seen.back()), 0.05) << "back in the breath-hold";
  EXPECT_EQ(volume_of_seq.at(seen.back().field_seq), hold_ml);
}

TEST_F(HapticsLoop, KeepsTickingOnAStaleFieldAndTakesTheNextOne) {
  const Field hold = field_at(300);
  publish(hold);
  bus::Subscriber<NeedleState> needles{"/haptics/needle"};
  bus::Subscriber<msg::HapticsStats> stats{"/haptics/stats"};
  auto haptics = start_haptics(config(30, {}));  // the hand waits
  // A model service publishes a field per surrogate sample: here every 20 ms.
  auto last_publish = std::chrono::steady_clock::now();
  const auto model_running = [&] {
    if (std::chrono::steady_clock::now() - last_publish < 20ms) return;
    publish(hold);
    last_publish = std::chrono::steady_clock::now();
  };
  std::vector<NeedleState> seen;
  read_needle(
      needles, seen, [](const auto& s) { return s.size() > 500; }, model_running);
  EXPECT_EQ(seen.back().flags & NeedleState::FLAG_FIELD_STALE, 0u);
  const std::uint64_t last_field = seen.back().field_seq;
  EXPECT_GT(last_field, 1u);
  fields_.reset();  // the model service stops: its topic goes away
  const std::size_t stopped = seen.size();
  read_needle(needles, seen, [&](const auto& s) { return s.size() >= stopped + 1500; });
  // Every tick still came (their seq runs on without a gap), on the field last seen, stale.
  for (std::size_t i = stopped; i < seen.size(); ++i)
    ASSERT_EQ(seen[i].header.seq, seen[i - 1].header.seq + 1);
  EXPECT_NE(seen.back().flags & NeedleState::FLAG_FIELD_STALE, 0u);
  EXPECT_EQ(seen.back().field_seq, last_field);
  // A new model service: its fields count from seq 1 again.
  const std::size_t resumed = seen.size();
  read_needle(
      needles, seen, [&](const auto& s) { return s.size() > resumed + 400; }, model_running);
  EXPECT_EQ(seen.back().flags & NeedleState::FLAG_FIELD_STALE, 0u);
  EXPECT_NE(seen.back().field_seq, last_field);  // the new service's field, not the held one
  // Once a second: the loop's own account, with ticks that match what was seen.
  std::optional<msg::HapticsStats> last;
  while (auto s = stats.next()) last = *s;
  ASSERT_TRUE(last.has_value());
  EXPECT_GE(last->ticks, 1000u);
  EXPECT_GT(last->period_p50_us, 0);
  std::printf(
      "haptics stats: period p50 %.1f µs, p99 %.1f µs, max %.1f µs, compute p99 %.1f µs, "
      "overruns %llu, realtime %d, memory locked %d\n",
      last->period_p50_us, last->period_p99_us, last->period_max_us, last->compute_p99_us,
      static_cast<unsigned long long>(last->overruns), int(last->realtime),
      int(last->memory_locked));
  haptics->signal(SIGINT);
  EXPECT_EQ(haptics->wait(), 0);
}

// The same with a real tidal-model turning this test's surrogate samples (tidal-spirometry's
// part, 50 Hz) into fields: stopped (SIGSTOP), the loop ticks on, holds the last field and flags
// it stale field_stale_ms ticks after it came; continued, it takes the next field; killed
// (SIGKILL) and started again, it takes the new process's fields.
TEST_F(HapticsLoop, KeepsTickingWhileTidalModelIsStoppedOrKilledAndFollowsItBack) {
  const volume::Geometry g = package_.ct.geometry;  // the phantom, breathing 0.02 mm/ml superior
  package_.a1.emplace(g, glm::vec3(0, 0, 0.02f));
  package_.a2.emplace(g, glm::vec3(0));
  package_.a3.emplace(g, glm::vec3(0));
  package_.meta.volume_max_ml = 800;
  package_.meta.flow_min_ml_s = -600;
  package_.meta.flow_max_ml_s = 900;
  package_.meta.phase_count = 14;
  volume::write_patient(folder_ / "patient.vdb", package_);
  const auto start_model = [&] {
    auto model = std::make_unique<ChildProcess>(
        std::vector<std::string>{TIDAL_MODEL_EXE, "--patient", (folder_ / "patient.vdb").string()});
    EXPECT_TRUE(model->read_line(30s).value_or("").starts_with("tidal-model: ready"));
    return model;
  };
  auto model = start_model();
  bus::Publisher<msg::SurrogateSample> surrogate{"/breathing/surrogate"};
  std::uint64_t samples = 0;
  auto last_sample = std::chrono::steady_clock::now() - 1s;
  const auto breathing = [&] {
    if (std::chrono::steady_clock::now() - last_sample < 20ms) return;
    msg::SurrogateSample sample;
    sample.header = {realtime_ns(), ++samples};
    sample.volume_ml = 300 + 100 * std::sin(0.1 * double(samples));
    sample.source = "test";
    surrogate.publish(sample);
    last_sample = std::chrono::steady_clock::now();
  };
  const auto stale = [](const NeedleState& s) {
    return (s.flags & NeedleState::FLAG_FIELD_STALE) != 0;
  };
  const auto ticked_throughout = [&](const std::vector<NeedleState>& seen, std::size_t from) {
    for (std::size_t i = std::max<std::size_t>(from, 1); i < seen.size(); ++i)
      ASSERT_EQ(seen[i].header.seq, seen[i - 1].header.seq + 1) << "a tick went missing";
  };
  bus::Subscriber<NeedleState> needles{"/haptics/needle"};
  auto haptics = start_haptics(config(60, {}));  // the hand waits outside
  std::vector<NeedleState> seen;
  read_needle(
      needles, seen, [&](const auto& s) { return s.size() > 500 && s.back().field_seq > 5; },
      breathing);
  ASSERT_FALSE(seen.empty());
  EXPECT_FALSE(stale(seen.back()));

  model->signal(SIGSTOP);
  const std::size_t stopped = seen.size();
  read_needle(
      needles, seen, [&](const auto& s) { return s.size() >= stopped + 1500; }, breathing);
  ticked_throughout(seen, stopped);
  const std::uint64_t held = seen.back().field_seq;
  EXPECT_TRUE(stale(seen.back()));
  // Stale from field_stale_ms (100) ticks after the held field came, not before.
  std::size_t came = seen.size() - 1, flagged = seen.size() - 1;
  while (came > 0 && seen[came - 1].field_seq == held) --came;
  while (flagged > came && stale(seen[flagged - 1])) --flagged;
  EXPECT_GT(came, 0u) << "the held field came before the test watched";
  EXPECT_NEAR(double(seen[flagged].header.seq - seen[came].header.seq), 100, 1.0);

  model->signal(SIGCONT);
  read_needle(
      needles, seen,
      [&](const auto& s) { return s.back().field_seq > held + 2 && !stale(s.back()); }, breathing);
  ticked_throughout(seen, stopped);

  model->signal(SIGKILL);
  model->wait();
  const std::size_t killed = seen.size();
  read_needle(
      needles, seen, [&](const auto& s) { return s.size() >= killed + 1000; }, breathing);
  ticked_throughout(seen, killed);
  EXPECT_TRUE(stale(seen.back()));
  const std::uint64_t held_at_kill = seen.back().field_seq;
  // Started again (its topic taken over from the dead one), read on while it loads.
  model = std::make_unique<ChildProcess>(
      std::vector<std::string>{TIDAL_MODEL_EXE, "--patient", (folder_ / "patient.vdb").string()});
  read_needle(
      needles, seen,
      [&](const auto& s) { return s.back().field_seq != held_at_kill && !stale(s.back()); },
      breathing);
  EXPECT_TRUE(model->read_line(1s).value_or("").starts_with("tidal-model: ready"));
  ticked_throughout(seen, killed);
  EXPECT_FALSE(stale(seen.back()));
  haptics->signal(SIGINT);
  EXPECT_EQ(haptics->wait(), 0);
  model->signal(SIGINT);
  EXPECT_EQ(model->wait(), 0);
}

// The topic backend (a recorded run replayed, or any process standing in for a device):
// DeviceState positions published here, in a device frame turned and shifted by a calibration,
// drive the needle. Each tick's tip is the calibrated position of a state published here, in
// the order published; pushed past the skin, the needle punctures it.
TEST_F(HapticsLoop, TheTopicBackendDrivesTheNeedleWithPublishedDeviceStates) {
  publish(field_at(300));
  // Device x is patient y (row-major rotation), its origin on the insertion line at y = -125.
  std::ofstream(folder_ / "haptics.toml") << fmt::format(
      "patient = \"patient.vdb\"\n[device]\nbackend = \"topic\"\n[calibration]\n"
      "rotation = [0, -1, 0, 1, 0, 0, 0, 0, 1]\ntranslation_mm = [{}, -125, {}]\n"
      "[needle]\ndirection = [0, 1, 0]\nramp_s = 0\n",
      kLineX, kLineZ);
  bus::Publisher<msg::DeviceState> states{"/haptics/device"};
  bus::Subscriber<NeedleState> needles{"/haptics/needle"};
  auto haptics = start_haptics((folder_ / "haptics.toml").string());
  // 0.02 mm a state, one every 2 ms: 10 mm/s, to 40 mm in (y = -85, through the skin).
  constexpr int kStates = 2000;
  const auto depth_of = [](int k) { return 0.02 * k; };
  int published = 0;
  auto last = std::chrono::steady_clock::now() - 1s;
  const auto hand = [&] {
    if (published == kStates || std::chrono::steady_clock::now() - last < 2ms) return;
    auto state = states.loan();
    state->header = {realtime_ns(), std::uint64_t(published + 1)};
    state->device = std::string_view("recorded");
    state->position_mm = {depth_of(published), 0, 0};
    state->device_seq = std::uint64_t(published + 1);
    state->status = msg::DeviceState::STATUS_CONNECTED;
    states.publish(std::move(state));
    ++published;
    last = std::chrono::steady_clock::now();
  };
  std::vector<NeedleState> seen;
  read_needle(
      needles, seen,
      [&](const auto& s) {
        return published == kStates && !s.empty() &&
               s.back().tip_patient_mm[1] >= -125 + depth_of(kStates - 1) - 1e-9;
      },
      hand);
  haptics->signal(SIGINT);
  EXPECT_EQ(haptics->wait(), 0);
  ASSERT_GT(seen.size(), 1000u);
  int k_before = 0;
  std::size_t moving = 0;
  for (const NeedleState& s : seen) {
    if (s.flags & NeedleState::FLAG_DEVICE_FAULT) continue;  // before the first state came
    ++moving;
    EXPECT_NEAR(s.tip_patient_mm[0], kLineX, 1e-9);
    EXPECT_NEAR(s.tip_patient_mm[2], kLineZ, 1e-9);
    const double depth = s.tip_patient_mm[1] + 125;
    const int k = int(std::lround(depth / 0.02));
    ASSERT_NEAR(depth, depth_of(k), 1e-9) << "not a published position: y " << s.tip_patient_mm[1];
    ASSERT_GE(k, k_before) << "out of order";
    k_before = k;
  }
  EXPECT_GT(moving, 1000u);
  EXPECT_EQ(seen.back().layers, 1) << "through the skin";
  EXPECT_EQ(seen.back().tissue_label, std::int32_t(motion::Tissue::body));
}

// A configuration mistake stops the process before its loop: exit 1 and one line naming the
// file, line, column and key; bad usage exits 2.
TEST_F(HapticsLoop, ABadConfigurationOrFlagIsOneLineAndExit1OrBadUsage2) {
  const std::string bad = (folder_ / "bad.toml").string();
  std::ofstream(bad) << "patient = \"patient.vdb\"\n[device]\nbackend = \"sim\"\n"
                        "[[device.move]]\nto_mm = [0, 0, 0]\n[calibration]\n"
                        "rotation = [1, 0, 0, 0, 1, 0, 0, 0.5, 1]\n";
  const testing::Result refused = testing::run({TIDAL_HAPTICS_EXE, "--config", bad});
  EXPECT_EQ(refused.exit_code, 1);
  EXPECT_TRUE(refused.output.starts_with("tidal-haptics: " + bad +
                                         ":7:12: [calibration] key \"rotation\" is not "
                                         "orthonormal"))
      << refused.output;
  EXPECT_EQ(std::count(refused.output.begin(), refused.output.end(), '\n'), 1) << refused.output;

  const std::string timings = (folder_ / "no-such-folder" / "ticks.csv").string();
  const testing::Result unwritable =
      testing::run({TIDAL_HAPTICS_EXE, "--config", config(0, {}), "--timings", timings});
  EXPECT_EQ(unwritable.exit_code, 1);
  EXPECT_TRUE(testing::contains(unwritable.output, "--timings " + timings + ": cannot write"))
      << unwritable.output;

  EXPECT_EQ(testing::run({TIDAL_HAPTICS_EXE}).exit_code, 2);  // --config is required
  EXPECT_EQ(testing::run({TIDAL_HAPTICS_EXE, "--config", bad, "--fast"}).exit_code, 2);
}

// The serial backend's closed loop over a real pty pair (socat) with tidal-device-emulator's
// haptic device: the hand pushes the stylus into bone (a wall), the wall holds it without the
// device gaining energy, forces come back within 2 ticks, and an unplugged device is flagged
// with zero force and taken back when it returns.
class SerialLoop : public HapticsLoop {
 protected:
  void SetUp() override {
    testing::PrivateDomain::SetUp();
    folder_ = std::filesystem::temp_directory_path() /
              fmt::format("tidal-haptics-{}-{}", ::getpid(), domain_);
    std::filesystem::create_directories(folder_);
    volume::Geometry g;  // bone for y >= 0, air before it
    g.size = {20, 20, 20};
    g.spacing_mm = glm::dvec3(2);
    g.origin_mm = glm::dvec3(-19);
    package_.ct = volume::Image(g, -1000.0f);
    package_.labels = volume::Labels(g);
    for (int k = 0; k < 20; ++k)
      for (int j = 10; j < 20; ++j)
        for (int i = 0; i < 20; ++i)
          package_.labels.at(i, j, k) = std::int32_t(motion::Tissue::ribs);
    volume::write_patient(folder_ / "patient.vdb", package_);
  }
  std::string path(const std::string& name) const { return (folder_ / name).string(); }
  std::unique_ptr<ChildProcess> start_pty_pair() {
    // socat stands in for the USB cable: at real-time priority where permitted (as the emulator
    // and tidal-haptics are), so that a busy machine does not stall the "cable" for 20 ms.
    std::vector<std::string> command{"/usr/bin/socat", "-d", "-d",
                                     "pty,raw,echo=0,link=" + path("a"),
                                     "pty,raw,echo=0,link=" + path("b")};
    if (::geteuid() == 0 && std::filesystem::exists("/usr/bin/chrt"))
      command.insert(command.begin(), {"/usr/bin/chrt", "-f", "60"});
    auto socat = std::make_unique<ChildProcess>(command);
    for (int i = 0;
         i < 200 && !(std::filesystem::exists(path("a")) && std::filesystem::exists(path("b")));
         ++i)
      std::this_thread::sleep_for(10ms);
    EXPECT_TRUE(std::filesystem::exists(path("b"))) << "socat made no pty pair";
    return socat;
  }
#ifdef TIDAL_EMULATOR_EXE
  std::unique_ptr<ChildProcess> start_device() {
    auto device = std::make_unique<ChildProcess>(
        std::vector<std::string>{TIDAL_EMULATOR_EXE, "haptic", "--pty", path("a"), "--from",
                                 "0,-10,0", "--to", "0,10,0", "--speed", "20"});
    EXPECT_EQ(device->read_line(10s).value_or(""), "ready");
    return device;
  }
#endif
  // The emulator's report lines: key=value pairs.
  static std::map<std::string, double> report(const std::string& line) {
    std::map<std::string, double> values;
    std::istringstream words(line);
    for (std::string word; words >> word;)
      if (const auto eq = word.find('='); eq != std::string::npos)
        values[word.substr(0, eq)] = std::stod(word.substr(eq + 1));
    return values;
  }
};

TEST_F(SerialLoop, AWallStaysStableForcesArriveWithinTwoTicksAndAnUnplugIsSurvived) {
#ifndef TIDAL_EMULATOR_EXE
  GTEST_SKIP() << "needs tidal-device-emulator (TIDAL_MODBUS)";
#else
  if (!std::filesystem::exists("/usr/bin/socat"))
    GTEST_SKIP() << "needs socat for a pty pair (scripts/install-deps.sh installs it)";
  auto socat = start_pty_pair();
  std::ofstream(folder_ / "haptics.toml") << fmt::format(
      "patient = \"patient.vdb\"\nreconnect_ms = 50\n[device]\nbackend = \"serial\"\n"
      "port = \"{}\"\ntimeout_ms = 100\n[needle]\ndirection = [0, 1, 0]\nramp_s = 0.05\n",
      path("b"));
  bus::Subscriber<NeedleState> needles{"/haptics/needle"};
  bus::Subscriber<msg::DeviceState> device_states{"/haptics/device"};
  auto haptics = start_haptics(path("haptics.toml"));  // first, so that it feels the contact
  auto device = start_device();
  // 3 s: the hand reaches the wall at 0.5 s and pushes on towards y = 10 mm.
  std::vector<std::map<std::string, double>> reports;
  while (reports.size() < 30)
    if (auto line = device->read_line(10s))
      reports.push_back(report(*line));
    else
      break;
  ASSERT_EQ(reports.size(), 30u);
  // The grip's spring 0.5 N/mm against bone's 5 N/mm (docs/haptics.md): it settles at
  // 10·0.5/5.5 mm into the wall, and stays there without its kinetic energy growing.
  const double approach_uj = reports[2]["energy_uj"];  // moving at 20 mm/s: 20 µJ
  EXPECT_NEAR(approach_uj, 0.5 * 0.1 * 20 * 20, 1.0);
  double settled_max_uj = 0;
  for (std::size_t r = 15; r < reports.size(); ++r) {
    EXPECT_NEAR(reports[r]["y_mm"], 10 * 0.5 / 5.5, 0.05) << "at " << reports[r]["t_ms"] << " ms";
    settled_max_uj = std::max(settled_max_uj, reports[r]["energy_uj"]);
  }
  EXPECT_LT(settled_max_uj, approach_uj / 1000) << "the wall gives the device energy";
  const auto& last = reports.back();
  std::printf("serial loop: latency max %g ticks, %g of %g force frames later than 2 ticks\n",
              last.at("latency_max_ticks"), last.at("late_frames"), last.at("force_frames"));
  EXPECT_GT(last.at("force_frames"), 2500);
  // Within 2 ticks for 9 in 10 frames: the frames cross socat and the emulator, which run at
  // normal priority, so on a loaded 2-core machine a few percent come later (122 of 2996 at
  // load 6); on an idle one fewer than 1 % do (docs/haptics.md).
  EXPECT_LE(last.at("late_frames"), 0.1 * last.at("force_frames")) << "p90 latency over 2 ticks";

  // Unplugged: force zero and flagged; back in, taken back without a restart.
  while (needles.next()) {
  }
  device->signal(SIGKILL);
  device->wait();
  socat->signal(SIGTERM);
  socat->wait();
  std::vector<NeedleState> seen;
  read_needle(needles, seen, [](const auto& s) {
    return s.size() > 200 && (s.back().flags & NeedleState::FLAG_DEVICE_FAULT) != 0;
  });
  ASSERT_FALSE(seen.empty());
  EXPECT_NE(seen.back().flags & NeedleState::FLAG_DEVICE_FAULT, 0u);
  const auto force_of = [](const NeedleState& s) {
    return glm::length(glm::dvec3(s.force_n[0], s.force_n[1], s.force_n[2]));
  };
  EXPECT_EQ(force_of(seen.back()), 0.0);
  auto state = device_states.latest();
  ASSERT_TRUE(state);
  EXPECT_NE(state->status & msg::DeviceState::STATUS_FAULT, 0u);
  EXPECT_EQ(state->status & msg::DeviceState::STATUS_CONNECTED, 0u);
  EXPECT_EQ(state->force_n[1], 0.0);
  state = {};
  socat = start_pty_pair();
  device = start_device();
  read_needle(needles, seen, [](const auto& s) {
    return !s.empty() && (s.back().flags & NeedleState::FLAG_DEVICE_FAULT) == 0 &&
           s.back().phase == NeedleState::PHASE_TOUCHING && s.back().force_n[1] < -1;
  });
  EXPECT_EQ(seen.back().flags & NeedleState::FLAG_DEVICE_FAULT, 0u);
  EXPECT_LT(seen.back().force_n[1], -1) << "the wall pushes back again";
  // Through the fault every tick came, each faulted one without force; the force came back
  // ramped in (ramp_s, 0.05 s), not at once.
  std::size_t faulted = 0, back = 0;
  for (std::size_t i = 0; i < seen.size(); ++i) {
    if (i > 0) {
      ASSERT_EQ(seen[i].header.seq, seen[i - 1].header.seq + 1) << "a tick went missing";
    }
    if ((seen[i].flags & NeedleState::FLAG_DEVICE_FAULT) == 0) continue;
    ++faulted;
    back = i + 1;
    EXPECT_EQ(force_of(seen[i]), 0.0) << "tick " << seen[i].header.seq;
  }
  EXPECT_GT(faulted, 200u);
  ASSERT_LT(back + 2, seen.size());
  EXPECT_LT(force_of(seen[back + 2]), 0.5 * force_of(seen.back())) << "no ramp after the fault";
  state = device_states.latest();
  ASSERT_TRUE(state);
  EXPECT_EQ(state->status & msg::DeviceState::STATUS_FAULT, 0u);
  EXPECT_NE(state->status & msg::DeviceState::STATUS_CONNECTED, 0u);
  state = {};
  haptics->signal(SIGINT);
  EXPECT_EQ(haptics->wait(), 0);
  device->signal(SIGINT);
  device->wait();
#endif
}

}  // namespace
}  // namespace tidal
