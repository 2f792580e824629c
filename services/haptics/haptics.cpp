#include "services/haptics/haptics.hpp"

#include <fmt/format.h>
#include <fmt/std.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>

#include "base/clock.hpp"
#include "base/percentile.hpp"
#include "base/thread_team.hpp"
#include "volume/displaced.hpp"
#include "volume/patient.hpp"
#include "volume/sampling.hpp"

namespace tidal::services::haptics {

namespace {

constexpr std::uint64_t kPeriodNs = 1'000'000;  // 1 kHz
constexpr double kDtS = 1e-3;

void copy3(std::array<double, 3>& to, const glm::dvec3& from) {
  for (int axis = 0; axis < 3; ++axis) to[std::size_t(axis)] = from[axis];
}

}  // namespace

void LoopStatistics::add(double period_us, double compute_us) {
  if (count_ == kWindow) return;
  periods_[count_] = period_us;
  computes_[count_] = compute_us;
  ++count_;
}

void LoopStatistics::summarise(msg::HapticsStats& stats) {
  // The one percentile (base/percentile.hpp), in place on a scratch copy: no allocation.
  const auto rank = [&](const std::array<double, kWindow>& values, double q) {
    std::copy(values.begin(), values.begin() + long(count_), scratch_.begin());
    return percentile_in_place(std::span<double>(scratch_.data(), count_), q);
  };
  if (count_ > 0) {
    stats.period_p50_us = rank(periods_, 0.5);
    stats.period_p99_us = rank(periods_, 0.99);
    stats.period_max_us = *std::max_element(periods_.begin(), periods_.begin() + long(count_));
    stats.compute_p99_us = rank(computes_, 0.99);
  }
  count_ = 0;
}

HapticsService::HapticsService(const HapticsConfig& config, std::unique_ptr<Device> device)
    : config_(config),
      device_(std::move(device)),
      needle_(config.tissues, config.needle),
      fields_(config.field_topic),
      needles_(config.needle_topic),
      stats_(config.stats_topic) {
  volume::PatientPackage patient = volume::read_patient(config.patient);  // IoError says why
  ct_ = std::move(patient.ct);
  labels_ = std::move(patient.labels);
  // Replaying DeviceState from the device topic: that topic is the log's, not ours.
  const auto* replay = std::get_if<TopicSettings>(&config.device);
  if (!replay || replay->topic != config.device_topic)
    device_states_ = std::make_unique<bus::Publisher<msg::DeviceState>>(config.device_topic);
  fault_message_.reserve(kFaultMessageBytes);
  try {  // here, so that the first tick has the device when it is there
    device_->open();
    device_open_.store(true, std::memory_order_release);
  } catch (const DeviceError& error) {
    fmt::print(stderr, "tidal-haptics: {}\n", error.what());
    reported_fault_ = true;
  }
  reconnect_thread_ = std::thread([this] { keep_device_open(); });
}

HapticsService::~HapticsService() {
  {
    const std::lock_guard lock(reconnect_mutex_);
    stopping_ = true;
  }
  reconnect_wake_.notify_one();
  reconnect_thread_.join();
  device_->close();
}

void HapticsService::keep_device_open() {
  std::unique_lock lock(reconnect_mutex_);
  while (!reconnect_wake_.wait_for(lock, std::chrono::milliseconds(config_.reconnect_ms),
                                   [this] { return stopping_; })) {
    if (device_open_.load(std::memory_order_acquire)) continue;  // the loop's
    lock.unlock();
    if (!fault_message_.empty()) {  // the loop's last words on it
      if (!reported_fault_) fmt::print(stderr, "tidal-haptics: {}\n", fault_message_);
      reported_fault_ = true;
      fault_message_.clear();
    }
    device_->close();
    try {
      device_->open();
      if (reported_fault_) fmt::print(stderr, "tidal-haptics: {} is back\n", device_->describe());
      reported_fault_ = false;
      device_open_.store(true, std::memory_order_release);  // the loop's again
    } catch (const DeviceError& error) {
      if (!reported_fault_) fmt::print(stderr, "tidal-haptics: {}\n", error.what());
      reported_fault_ = true;
    }
    lock.lock();
  }
}

void HapticsService::hand_over_device(const std::string& why) {
  // Into reserved capacity: no allocation (a longer message is cut).
  fault_message_.assign(why, 0, std::min(why.size(), fault_message_.capacity()));
  last_device_ = {};  // not ok again before its first reading
  device_open_.store(false, std::memory_order_release);
}

HapticsService::DeviceStep HapticsService::read_device() {
  const bool open = device_open_.load(std::memory_order_acquire);
  if (open && !device_was_open_ && counters_.device_faults > 0) ++counters_.reconnects;
  device_was_open_ = open;
  if (!open) return {};
  const Result<std::optional<DeviceReading>> reading = device_->read();
  if (!reading) {
    hand_over_device(reading.error());
    device_was_open_ = false;
    return {};
  }
  if (*reading) {
    last_device_.ok = !(*reading)->motor_fault;
    last_device_.position_mm = (*reading)->position_mm;
    last_device_.buttons = (*reading)->buttons;
    last_device_.seq = (*reading)->seq;
  }
  return last_device_;
}

void HapticsService::borrow_field() {
  // While the topic is absent, look for it every 250th tick only (each look is a shm_open).
  if (fields_.status() != bus::SubscriberStatus::Connected && counters_.ticks % 250 != 0) return;
  bus::Sample<msg::MotionField> newest = fields_.latest();
  if (newest && (!field_ || newest->header.seq != field_->header.seq ||
                 newest.publish_ns() != field_.publish_ns())) {
    field_ = std::move(newest);  // the older one goes back to the publisher
    field_tick_ = counters_.ticks;
  }
}

void HapticsService::tick() {
  DeviceStep device = read_device();
  borrow_field();
  std::uint32_t flags = 0;
  volume::DisplacementView field;
  if (field_) {
    field = volume::view_of(*field_);
    if (counters_.ticks - field_tick_ > std::uint64_t(config_.field_stale_ms)) {
      flags |= msg::NeedleState::FLAG_FIELD_STALE;
      ++counters_.stale_ticks;
    }
  } else {
    flags |= msg::NeedleState::FLAG_NO_FIELD;
  }
  const glm::dvec3 tip_mm = config_.calibration.to_patient(device.position_mm);
  const glm::dvec3 tip_reference_mm = volume::displaced(field, tip_mm);
  const std::int32_t label = volume::sample_nearest(labels_, tip_reference_mm, 0);
  const float hu = volume::sample_linear(ct_, tip_reference_mm, -1000.0f);
  const haptic::NeedleOutput out =
      needle_.step({tip_mm, tip_reference_mm, label, &field, kDtS, device.ok});
  if (!device.ok) {
    flags |= msg::NeedleState::FLAG_DEVICE_FAULT;
    ++counters_.device_faults;
  }
  if (out.clamped) flags |= msg::NeedleState::FLAG_FORCE_CLAMPED;
  if (device_was_open_ && device_->has_force()) {
    const glm::dvec3 force =
        device.ok ? config_.calibration.force_to_device(out.force_n) : glm::dvec3(0.0);
    if (const Status sent = device_->command_force(force, device.seq); !sent) {
      hand_over_device(sent.error());  // a port that cannot be written is gone too
      device_was_open_ = false;
    }
  }
  publish(device, out, tip_mm, tip_reference_mm, label, hu, flags);
  ++counters_.ticks;
}

void HapticsService::publish(const DeviceStep& device, const haptic::NeedleOutput& out,
                             const glm::dvec3& tip_mm, const glm::dvec3& tip_reference_mm,
                             std::int32_t label, float hu, std::uint32_t flags) {
  const std::uint64_t stamp = realtime_ns();
  if (device_states_) {
    if (bus::Loan<msg::DeviceState> state = device_states_->loan()) {
      state->header = {stamp, device_states_->published() + 1};
      state->device = std::string_view(config_.device_name);
      copy3(state->position_mm, device.position_mm);
      state->orientation = {1, 0, 0, 0};
      copy3(state->force_n,
            device.ok ? config_.calibration.force_to_device(out.force_n) : glm::dvec3(0.0));
      state->buttons = device.buttons;
      state->device_seq = device.seq;
      state->status =
          (device_was_open_ ? msg::DeviceState::STATUS_CONNECTED : 0u) |
          (device_->has_force() && device.ok ? msg::DeviceState::STATUS_FORCE_ENABLED : 0u) |
          (out.clamped ? msg::DeviceState::STATUS_FORCE_CLAMPED : 0u) |
          (device.ok ? 0u : msg::DeviceState::STATUS_FAULT);
      device_states_->publish(std::move(state));
    }
  }
  if (bus::Loan<msg::NeedleState> needle = needles_.loan()) {
    needle->header = {stamp, needles_.published() + 1};
    copy3(needle->tip_mm, tip_reference_mm);
    copy3(needle->tip_patient_mm, tip_mm);
    copy3(needle->direction, needle_.settings().direction);
    needle->depth_mm = out.depth_mm;
    copy3(needle->force_n, device.ok ? out.force_n : glm::dvec3(0.0));
    needle->axial_force_n = out.axial_force_n;
    needle->tissue_label = label;
    needle->tissue_hu = hu;
    needle->field_seq = field_ ? field_->header.seq : 0;
    needle->phase = std::uint8_t(out.phase);
    needle->layers = std::uint8_t(out.layers);
    needle->flags = flags;
    needles_.publish(std::move(needle));
  }
}

void HapticsService::publish_stats() {
  msg::HapticsStats stats;
  stats.header = {realtime_ns(), stats_.published() + 1};
  statistics_.summarise(stats);
  stats.ticks = counters_.ticks;
  stats.overruns = counters_.overruns;
  stats.device_faults = counters_.device_faults;
  stats.field_seq = field_ ? field_->header.seq : 0;
  stats.realtime = realtime_problem_.empty() && config_.realtime_priority > 0;
  stats.priority = stats.realtime ? config_.realtime_priority : 0;
  stats.memory_locked = memory_locked_;
  stats_.publish(stats);
}

void HapticsService::run(const std::atomic<bool>& stop) {
  if (config_.realtime_priority > 0) {
    realtime_problem_ = set_realtime_priority(config_.realtime_priority);
    if (!realtime_problem_.empty())
      fmt::print(stderr,
                 "tidal-haptics: warning: {}; the loop runs at normal priority and its period "
                 "will jitter (HapticsStats.realtime = false)\n",
                 realtime_problem_);
  }
  memory_locked_ = ::mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
  if (!memory_locked_)
    fmt::print(stderr,
               "tidal-haptics: warning: mlockall failed ({}): page faults may delay ticks\n",
               std::strerror(errno));
  const std::uint64_t spin_ns = std::uint64_t(config_.spin_us) * 1000u;
  std::uint64_t deadline = monotonic_ns();
  while (!stop.load(std::memory_order_relaxed)) {
    deadline += kPeriodNs;
    const std::uint64_t start = sleep_until_ns(deadline, spin_ns);
    if (start > deadline + kPeriodNs) {  // a whole period late: count it, do not burst
      ++counters_.overruns;
      deadline = start;
    }
    tick();
    const std::uint64_t end = monotonic_ns();
    if (previous_start_ns_ != 0)
      statistics_.add(double(start - previous_start_ns_) * 1e-3, double(end - start) * 1e-3);
    previous_start_ns_ = start;
    if (recorded_ < timings_.size()) timings_[recorded_++] = {start, std::uint32_t(end - start)};
    if (statistics_.full()) publish_stats();
  }
}

}  // namespace tidal::services::haptics
