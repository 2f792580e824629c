// The haptic tick allocates nothing (STYLE.md: hot paths never allocate): this binary replaces
// the global operator new with one that counts, runs the real HapticsService's tick() on a
// sim hand going into tissue and a field published here, and counts around N ticks.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <new>

#include "base/clock.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/motion_field.hpp"
#include "msg/needle_state.hpp"
#include "services/haptics/devices/sim.hpp"
#include "services/haptics/haptics.hpp"
#include "support/domain.hpp"
#include "volume/patient.hpp"

namespace {
std::atomic<std::uint64_t> allocations{0};
}  // namespace

void* operator new(std::size_t size) {
  allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
  return operator new(size);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}

namespace tidal::services::haptics {
namespace {

class HapticsTick : public testing::PrivateDomain {};

TEST_F(HapticsTick, AllocatesNothing) {
  // A 20³ patient of 2 mm voxels: air for y < 10 mm, body beyond; liver beyond 20 mm.
  volume::Geometry g;
  g.size = {20, 20, 20};
  g.spacing_mm = glm::dvec3(2);
  volume::PatientPackage patient;
  patient.ct = volume::Image(g, -1000.0f);
  patient.labels = volume::Labels(g);
  for (int k = 0; k < 20; ++k)
    for (int j = 5; j < 20; ++j)
      for (int i = 0; i < 20; ++i) patient.labels.at(i, j, k) = j < 10 ? 1 : 4;
  const auto file = std::filesystem::temp_directory_path() / ("haptics-tick-" + domain_ + ".vdb");
  volume::write_patient(file, patient);

  bus::Publisher<msg::MotionField> fields("/model/field",
                                          {.slots = 4, .trailing_capacity = 3 * 8000});
  const auto publish_field = [&](float shift) {
    auto field = fields.loan();
    field->header.seq = fields.published() + 1;
    field->size = {20, 20, 20};
    field->spacing_mm = {2, 2, 2};
    field->direction = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    (void)field->displacement_mm.resize(3 * 8000);
    for (std::size_t v = 0; v < 8000; ++v) field->displacement_mm.data()[3 * v + 2] = shift;
    fields.publish(std::move(field));
  };
  publish_field(0);

  HapticsConfig config;
  config.patient = file;
  config.backend = "sim";
  config.needle.direction = {0, 1, 0};
  SimSettings sim;
  sim.start_mm = {20, 0, 20};
  sim.moves = {{.to_mm = {20, 36, 20}, .speed_mm_s = 20, .pause_s = 10}};
  HapticsService service(config, std::make_unique<SimDevice>(sim));
  bus::Subscriber<msg::NeedleState> needles{"/haptics/needle"};

  std::uint64_t now = monotonic_ns();
  for (int i = 0; i < 100; ++i) service.tick(now += 1'000'000);  // attach, first borrow
  const std::uint64_t before = allocations.load();
  for (int i = 0; i < 3000; ++i) {       // through the skin and the liver's surface, a new field
    if (i == 1500) publish_field(1.5f);  // published here: not counted below
    const std::uint64_t at = allocations.load();
    service.tick(now += 1'000'000);
    EXPECT_EQ(allocations.load() - at, 0u) << "tick " << i;
    if (HasFailure()) break;
  }
  const std::uint64_t during = allocations.load() - before;
  std::filesystem::remove(file);
  EXPECT_EQ(during, 0u);
  auto last = needles.latest();
  ASSERT_TRUE(last);
  EXPECT_EQ(last->header.seq, 3100u);  // every tick published
  EXPECT_EQ(last->layers, 2);          // skin, then liver: the model did its work
  EXPECT_NE(last->force_n[2], 0.0);    // the shifted field pulls sideways
  EXPECT_EQ(last->field_seq, 2u);
}

}  // namespace
}  // namespace tidal::services::haptics
