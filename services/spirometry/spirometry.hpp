// The spirometry service (ARCHITECTURE §2): reads a breathing Device, runs every value through
// the SignalChain and publishes msg::SurrogateSample on /breathing/surrogate at the device's
// rate. A device fault is a state, never an exit: the device is closed and reopened with
// exponential back-off, and meanwhile the samples say so in their quality flags.
//
// What is published when there is no good value (docs/spirometry.md "Quality"): the last good
// volume, flow and raw value again, flagged STALE (no value in time), DEVICE_ERROR | STALE
// (the device failed, reconnecting) or OUT_OF_RANGE (the value failed the range check, or the
// device flagged it itself; raw is then the rejected value). After a start or a reconnect the
// derivative's window must fill before a value counts as good (STALE until then). Downstream a
// held value keeps the last field. Nothing is published before the first good value, and no
// value is ever NaN, infinite or beyond float's range (readers such as the model compute in
// float: a volume of 1e39 ml is out of range whatever range_ml says).
//
// A SpirometryService belongs to one thread. Construction throws (bus::Error); run does not.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "bus/publisher.hpp"
#include "msg/surrogate_sample.hpp"
#include "services/spirometry/config.hpp"
#include "services/spirometry/device.hpp"
#include "services/spirometry/signal.hpp"

namespace tidal::services::spirometry {

// The published samples by their quality flags (a sample may count in several), and the
// device's faults.
struct SpirometryCounters {
  std::uint64_t published = 0;
  std::uint64_t good = 0;           // quality 0 or only DRIFT_CORRECTED
  std::uint64_t stale = 0;          // flagged STALE: no value in time, reconnecting, or settling
  std::uint64_t out_of_range = 0;   // flagged OUT_OF_RANGE
  std::uint64_t device_errors = 0;  // DeviceErrors from open() or read()
  std::uint64_t reconnects = 0;     // successful opens after the first
};

class SpirometryService {
 public:
  SpirometryService(const SpirometryConfig& config, std::unique_ptr<Device> device,
                    std::string topic = "/breathing/surrogate");
  // Reads and publishes until `stop` is set; `stop` is seen within one sample period or back-off
  // step.
  void run(const std::atomic<bool>& stop);
  const SpirometryCounters& counters() const { return counters_; }
  const Device& device() const { return *device_; }

 private:
  enum class State { starting, good, stale, out_of_range, failed };
  Status step();         // one read, published; a failed read is the Status
  Status open_device();  // a DeviceError from open() as the Status
  void reconnect_wait(const std::atomic<bool>& stop);
  void publish(double volume_ml, double flow_ml_s, double raw, std::uint32_t quality,
               std::uint64_t stamp_ns);
  void publish_held(std::uint32_t quality);
  // Whether this is a change of state: only changes are logged (one line each).
  bool enter(State state);

  SpirometryConfig config_;
  std::unique_ptr<Device> device_;
  bus::Publisher<msg::SurrogateSample> surrogate_;
  SignalChain chain_;
  std::string source_;
  std::chrono::milliseconds read_timeout_;
  bool open_ = false;
  bool ever_opened_ = false;
  int backoff_ms_;
  State state_ = State::starting;
  bool have_good_ = false;
  double last_volume_ml_ = 0, last_flow_ml_s_ = 0, last_raw_ = 0;
  SpirometryCounters counters_;
};

}  // namespace tidal::services::spirometry
