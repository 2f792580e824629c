// The haptics service (ARCHITECTURE §2): at 1 kHz, reads a haptic device, borrows the newest
// /model/field, maps the needle tip into the reference (volume/displaced.hpp: what is seen is
// what is felt), samples the CT and labels there, steps the needle model, sends the force and
// publishes /haptics/device, /haptics/needle and, once a second, /haptics/stats.
//
//   HapticsService service(load_config(path), make_device(config));
//   service.run(stop);      // 1 kHz on absolute deadlines until `stop`
//
// Construction loads the patient, creates the topics (throws tidal::Error) and opens the
// device; after that nothing throws, and tick() allocates nothing, takes no lock and calls the
// system only for the device's I/O, a publish's futex wake, and a topic that is absent (once
// per 250 ticks). A device that fails is handed to the service's reconnect thread, which
// reopens it every reconnect_ms and hands it back; meanwhile the ticks go on with force zero
// and FLAG_DEVICE_FAULT. Apart from that thread, a service belongs to one thread.
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <thread>

#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "haptic/needle.hpp"
#include "msg/device_state.hpp"
#include "msg/haptics_stats.hpp"
#include "msg/motion_field.hpp"
#include "msg/needle_state.hpp"
#include "services/haptics/config.hpp"
#include "services/haptics/device.hpp"
#include "volume/volume.hpp"

namespace tidal::services::haptics {

struct HapticsCounters {
  std::uint64_t ticks = 0;
  std::uint64_t overruns = 0;       // ticks that began after their deadline had passed
  std::uint64_t device_faults = 0;  // ticks without a usable device
  std::uint64_t reconnects = 0;
  std::uint64_t stale_ticks = 0;  // ticks with FLAG_FIELD_STALE
};

// One tick as the loop timed it (`tidal-haptics --timings`, bench/haptic_loop).
struct TickTiming {
  std::uint64_t start_ns = 0;    // CLOCK_MONOTONIC, when its wait ended
  std::uint32_t compute_ns = 0;  // its work: tick()
};

// Period and compute time of the last second's ticks, nearest-rank percentiles.
class LoopStatistics {
 public:
  static constexpr std::size_t kWindow = 1000;
  void add(double period_us, double compute_us);
  bool full() const { return count_ == kWindow; }
  // Fills the stats message's timing fields and starts a new window.
  void summarise(msg::HapticsStats& stats);

 private:
  std::array<double, kWindow> periods_{}, computes_{}, scratch_{};
  std::size_t count_ = 0;
};

class HapticsService {
 public:
  HapticsService(const HapticsConfig& config, std::unique_ptr<Device> device);
  ~HapticsService();

  // One tick: everything but the wait.
  void tick();
  // SCHED_FIFO (when asked and permitted), mlockall, then tick() at 1 kHz on absolute
  // deadlines until `stop` is set.
  void run(const std::atomic<bool>& stop);

  // run() also keeps each tick's timing in `record`, until it is full (no allocation).
  void record_timings(std::span<TickTiming> record) {
    timings_ = record;
    recorded_ = 0;
  }
  std::span<const TickTiming> timings() const { return timings_.first(recorded_); }

  const HapticsCounters& counters() const { return counters_; }
  const std::string& realtime_problem() const { return realtime_problem_; }
  const Device& device() const { return *device_; }

 private:
  struct DeviceStep {
    bool ok = false;
    glm::dvec3 position_mm{0.0};
    std::uint32_t buttons = 0;
    std::uint64_t seq = 0;
  };
  DeviceStep read_device();
  // The device goes to the reconnect thread, with why it failed.
  void hand_over_device(const std::string& why);
  // The reconnect thread: every reconnect_ms, reopens a device the loop handed over.
  void keep_device_open();
  void borrow_field();
  void publish(const DeviceStep& device, const haptic::NeedleOutput& out, const glm::dvec3& tip_mm,
               const glm::dvec3& tip_reference_mm, std::int32_t label, float hu,
               std::uint32_t flags);
  void publish_stats();

  HapticsConfig config_;
  std::unique_ptr<Device> device_;
  volume::Image ct_;
  volume::Labels labels_;
  haptic::NeedleModel needle_;
  bus::Subscriber<msg::MotionField> fields_;
  bus::Sample<msg::MotionField> field_;  // the field in use, borrowed until a newer one comes
  std::uint64_t field_tick_ = 0;         // the tick it came
  std::unique_ptr<bus::Publisher<msg::DeviceState>> device_states_;  // none when replaying
  bus::Publisher<msg::NeedleState> needles_;
  bus::Publisher<msg::HapticsStats> stats_;
  // The device is the loop's while device_open_ is true and the reconnect thread's while it
  // is false (handed over with release/acquire): reopening may block, allocate and print, so
  // the 1 kHz loop never does it.
  std::atomic<bool> device_open_{false};
  bool device_was_open_ = false;  // the loop's view this tick
  static constexpr std::size_t kFaultMessageBytes = 1024;
  std::string fault_message_;    // why the loop handed the device over (reserved: no allocation)
  bool reported_fault_ = false;  // the reconnect thread's: a fault printed, "is back" not yet
  std::mutex reconnect_mutex_;   // for the reconnect thread's sleep; the loop never takes it
  std::condition_variable reconnect_wake_;
  bool stopping_ = false;  // under reconnect_mutex_
  std::thread reconnect_thread_;
  DeviceStep last_device_;
  HapticsCounters counters_;
  LoopStatistics statistics_;
  std::uint64_t previous_start_ns_ = 0;
  std::span<TickTiming> timings_;
  std::size_t recorded_ = 0;
  std::string realtime_problem_;
  bool memory_locked_ = false;
};

}  // namespace tidal::services::haptics
