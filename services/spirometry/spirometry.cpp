#include "services/spirometry/spirometry.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <thread>

#include "services/spirometry/devices/paced.hpp"

namespace tidal::services::spirometry {

namespace {
using Sample = msg::SurrogateSample;
constexpr std::uint32_t kRejected = Sample::QUALITY_OUT_OF_RANGE | Sample::QUALITY_DEVICE_ERROR;
}  // namespace

SpirometryService::SpirometryService(const SpirometryConfig& config, std::unique_ptr<Device> device,
                                     std::string topic)
    : config_(config),
      device_(std::move(device)),
      surrogate_(std::move(topic)),
      chain_(config.signal, device_->quantity(), config.calibration),
      source_(device_->source()),
      // Two periods without a value make a sample stale; at least 20 ms, for fast devices.
      read_timeout_(std::max<std::chrono::milliseconds::rep>(
          20, std::chrono::milliseconds::rep(2000.0 / device_->rate_hz()))),
      backoff_ms_(config.reconnect.initial_ms) {}

bool SpirometryService::enter(State state) {
  if (state == state_) return false;
  state_ = state;
  return true;
}

void SpirometryService::publish(double volume_ml, double flow_ml_s, double raw,
                                std::uint32_t quality, std::uint64_t stamp_ns) {
  bus::Loan<Sample> sample = surrogate_.loan();
  if (!sample) return;  // every slot borrowed by readers: this sample is lost, not late
  sample->header.seq = surrogate_.published() + 1;
  sample->header.stamp_ns = stamp_ns;
  sample->volume_ml = volume_ml;
  sample->flow_ml_s = flow_ml_s;
  sample->raw = finite_as_float(raw) ? raw : 0;
  sample->quality = quality;
  sample->source = source_;
  surrogate_.publish(std::move(sample));
  ++counters_.published;
  if ((quality & ~Sample::QUALITY_DRIFT_CORRECTED) == 0) ++counters_.good;
  if (quality & Sample::QUALITY_STALE) ++counters_.stale;
  if (quality & Sample::QUALITY_OUT_OF_RANGE) ++counters_.out_of_range;
}

void SpirometryService::publish_held(std::uint32_t quality) {
  if (have_good_) publish(last_volume_ml_, last_flow_ml_s_, last_raw_, quality, realtime_ns());
}

void SpirometryService::reconnect_wait(const std::atomic<bool>& stop) {
  // Flagged samples go on at the device's rate while we wait, so readers see the fault.
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(backoff_ms_);
  const auto period = period_of(device_->rate_hz());
  auto next = std::chrono::steady_clock::now();
  while (!stop.load(std::memory_order_relaxed) && next < until) {
    publish_held(Sample::QUALITY_DEVICE_ERROR | Sample::QUALITY_STALE);
    next += period;
    std::this_thread::sleep_until(std::min(next, until));
  }
  backoff_ms_ = std::min(backoff_ms_ * 2, config_.reconnect.max_ms);
}

Status SpirometryService::step() {
  const Result<std::optional<Reading>> read = device_->read(read_timeout_);
  if (!read) return Failed{read.error()};
  const std::optional<Reading>& reading = *read;
  if (!reading) {
    if (enter(State::stale))
      fmt::print(stderr, "tidal-spirometry: {}: no value for {} ms: samples flagged stale\n",
                 device_->describe(), read_timeout_.count());
    publish_held(Sample::QUALITY_STALE);
    return {};
  }
  if (reading->quality & kRejected) {
    // The device says the value is no good (a lost marker, a sensor fault): it goes nowhere
    // near the filters, whose stamps bridge the gap.
    if (enter(State::out_of_range))
      fmt::print(stderr,
                 "tidal-spirometry: {}: the device flags its values (raw {}): samples hold the "
                 "last good value\n",
                 device_->describe(), reading->raw);
    if (have_good_)
      publish(last_volume_ml_, last_flow_ml_s_, reading->raw, reading->quality, reading->stamp_ns);
    return {};
  }
  const Processed out = chain_.add(reading->raw, reading->stamp_ns);
  const std::uint32_t quality = reading->quality | out.quality;
  if (quality & kRejected) {
    if (enter(State::out_of_range))
      fmt::print(stderr,
                 "tidal-spirometry: {}: value {} ml (raw {}) outside range_ml: samples hold the "
                 "last good value\n",
                 device_->describe(), out.volume_ml, reading->raw);
    if (have_good_)
      publish(last_volume_ml_, last_flow_ml_s_, reading->raw, quality, reading->stamp_ns);
    return {};
  }
  if (!out.settled) {  // v' not known yet (start, reconnect): not a good sample either
    publish_held(Sample::QUALITY_STALE);
    return {};
  }
  if (enter(State::good))
    fmt::print(stderr, "tidal-spirometry: {}: values coming\n", device_->describe());
  have_good_ = true;
  last_volume_ml_ = out.volume_ml;
  last_flow_ml_s_ = out.flow_ml_s;
  last_raw_ = reading->raw;
  publish(out.volume_ml, out.flow_ml_s, reading->raw, quality, reading->stamp_ns);
  return {};
}

void SpirometryService::run(const std::atomic<bool>& stop) {
  while (!stop.load(std::memory_order_relaxed)) {
    Status status = open_ ? Status{} : open_device();
    if (status) status = step();
    if (!status) {
      ++counters_.device_errors;
      device_->close();
      open_ = false;
      if (enter(State::failed))
        fmt::print(stderr, "tidal-spirometry: {}; reconnecting with back-off from {} ms\n",
                   status.error(), backoff_ms_);
      reconnect_wait(stop);
    }
  }
  device_->close();
}

Status SpirometryService::open_device() {
  try {
    device_->open();
  } catch (const DeviceError& error) {  // opening is set-up: it may throw, a read may not
    return Failed{error.what()};
  }
  open_ = true;
  if (ever_opened_) ++counters_.reconnects;
  ever_opened_ = true;
  backoff_ms_ = config_.reconnect.initial_ms;
  chain_.restart();  // the gap must not count as one long slope
  return {};
}

}  // namespace tidal::services::spirometry
