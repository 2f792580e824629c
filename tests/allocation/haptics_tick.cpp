// The haptic tick allocates nothing (STYLE.md: hot paths never allocate): this binary replaces
// the global operator new with one that counts this thread's allocations, runs the real
// HapticsService's tick() on a sim hand going into tissue and a field published here, and on a
// device unplugged and reconnected, and counts around each tick.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <new>
#include <thread>

#include "base/clock.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "msg/motion_field.hpp"
#include "msg/needle_state.hpp"
#include "services/haptics/device.hpp"
#include "services/haptics/devices/hid.hpp"
#include "services/haptics/devices/sim.hpp"
#include "services/haptics/haptics.hpp"
#include "support/domain.hpp"
#include "volume/patient.hpp"

namespace {
// This thread's: the service's reconnect thread allocates as it likes.
thread_local std::uint64_t allocations = 0;
}  // namespace

void* operator new(std::size_t size) {
  ++allocations;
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

class HapticsTick : public testing::PrivateDomain {
 protected:
  // A 20³ patient of 2 mm voxels: air for y < 10 mm, body beyond; liver beyond 20 mm.
  std::filesystem::path write_patient() {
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
    return file;
  }
};

TEST_F(HapticsTick, AllocatesNothing) {
  const auto file = write_patient();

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

  for (int i = 0; i < 100; ++i) service.tick();  // attach, first borrow
  const std::uint64_t before = allocations;
  for (int i = 0; i < 3000; ++i) {       // through the skin and the liver's surface, a new field
    if (i == 1500) publish_field(1.5f);  // published here: not counted below
    const std::uint64_t at = allocations;
    service.tick();
    EXPECT_EQ(allocations - at, 0u) << "tick " << i;
    if (HasFailure()) break;
  }
  const std::uint64_t during = allocations - before;
  std::filesystem::remove(file);
  EXPECT_EQ(during, 0u);
  auto last = needles.latest();
  ASSERT_TRUE(last);
  EXPECT_EQ(last->header.seq, 3100u);  // every tick published
  EXPECT_EQ(last->layers, 2);          // skin, then liver: the model did its work
  EXPECT_NE(last->force_n[2], 0.0);    // the shifted field pulls sideways
  EXPECT_EQ(last->field_seq, 2u);
}

// A force device in the body that the test unplugs: reads fail (with a message as long as a
// real device's) until it is opened again, and its first `refusals` openings fail.
class UnpluggableDevice final : public Device {
 public:
  std::atomic<bool> unplugged{false};
  std::atomic<int> refusals{0}, opens{0};
  void open() override {
    ++opens;
    if (refusals > 0) {
      --refusals;
      throw DeviceError("unpluggable: cannot open: No such file or directory; is it plugged in?");
    }
    unplugged = false;
  }
  Result<std::optional<DeviceReading>> read() override {
    if (unplugged) return Failed{"unpluggable: the device is gone (end of file); reconnecting"};
    DeviceReading reading;
    reading.position_mm = {20, 30, 20};
    reading.seq = ++seq_;
    return std::optional<DeviceReading>(reading);
  }
  Status command_force(const glm::dvec3&, std::uint64_t) override { return {}; }
  void close() noexcept override {}
  std::string describe() const override { return "unpluggable"; }
  bool has_force() const override { return true; }

 private:
  std::uint64_t seq_ = 0;
};

// Unplugged: the ticks go on with force zero and flagged, allocating nothing while the
// service's reconnect thread tries to reopen it (3 refusals, then back); the tick on which the
// device fails allocates only the message the device's read() made.
TEST_F(HapticsTick, AllocatesNothingWhileADeviceIsUnpluggedAndReconnected) {
  const auto file = write_patient();
  HapticsConfig config;
  config.patient = file;
  config.backend = "unpluggable";
  config.reconnect_ms = 1;
  config.needle.direction = {0, 1, 0};
  auto owned = std::make_unique<UnpluggableDevice>();
  UnpluggableDevice& device = *owned;
  HapticsService service(config, std::move(owned));
  bus::Subscriber<msg::NeedleState> needles{"/haptics/needle"};
  const auto faulted = [&] {
    auto needle = needles.latest();
    return needle && (needle->flags & msg::NeedleState::FLAG_DEVICE_FAULT) != 0;
  };
  for (int i = 0; i < 100; ++i) service.tick();
  ASSERT_FALSE(faulted());

  device.refusals = 3;
  device.unplugged = true;
  std::uint64_t at = allocations;
  service.tick();
  EXPECT_LE(allocations - at, 1u) << "the device's message, and nothing of the loop's";
  EXPECT_TRUE(faulted());
  int ticks = 0;
  std::uint64_t during = 0;
  for (; ticks < 100'000; ++ticks) {  // the reconnect thread needs a few milliseconds
    at = allocations;
    service.tick();
    during += allocations - at;
    if (!faulted()) break;
    auto needle = needles.latest();
    EXPECT_EQ(glm::length(glm::dvec3(needle->force_n[0], needle->force_n[1], needle->force_n[2])),
              0.0);
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  EXPECT_EQ(during, 0u) << "over " << ticks << " ticks of the fault";
  EXPECT_FALSE(faulted()) << "not back after " << ticks << " ticks";
  EXPECT_EQ(device.opens, 1 + 3 + 1);  // at construction, refused thrice, back
  EXPECT_EQ(service.counters().reconnects, 1u);
  EXPECT_GE(service.counters().device_faults, 1u);
  std::filesystem::remove(file);
}

// A HID force device's reports, one waiting per tick, from fixed memory (allocates nothing).
class OneReportATick final : public HidReports {
 public:
  void open() override {}
  Result<std::size_t> read(std::span<std::uint8_t> report) override {
    waiting_ = !waiting_;
    if (!waiting_) return std::size_t(0);
    report[0] = 1;
    report[1] = std::uint8_t(++count_);
    return std::size_t(7);
  }
  Status write(std::span<const std::uint8_t>) override { return {}; }
  void close() noexcept override {}

 private:
  bool waiting_ = false;
  std::uint8_t count_ = 0;
};

// The hid backend's reads and force reports, as the tick calls them, allocate nothing.
TEST(HidDeviceInTheTick, ReadsAndWritesWithoutAllocating) {
  HidSettings settings;
  settings.report_id = 1;
  settings.report_size_bytes = 7;
  for (std::size_t a = 0; a < 3; ++a)
    settings.axes[a] = {1 + 2 * a, hid::ValueType::int16, hid::ByteOrder::little, 0.1};
  HidForceReport force;
  force.report_id = 2;
  force.report_size_bytes = 7;
  for (std::size_t a = 0; a < 3; ++a)
    force.axes[a] = {1 + 2 * a, hid::ValueType::int16, hid::ByteOrder::little, 1000};
  settings.force = force;
  HidDevice device(settings, std::make_unique<OneReportATick>());
  device.open();
  const std::uint64_t before = allocations;
  std::uint64_t readings = 0;
  for (int tick = 0; tick < 1000; ++tick) {
    const auto reading = device.read();
    ASSERT_TRUE(reading);
    if (*reading) ++readings;
    ASSERT_TRUE(device.command_force({0.5, -1, 2}, 0));
  }
  EXPECT_EQ(allocations - before, 0u);
  EXPECT_EQ(readings, 1000u);  // the device's one report each time, drained in one call
}

}  // namespace
}  // namespace tidal::services::haptics
