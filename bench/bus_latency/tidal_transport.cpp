// `tidal`: this project's bus (libs/bus), zero-copy. Every payload size travels as a
// MotionField whose trailing displacement_mm array holds exactly the payload's bytes (a 128³
// field is the 24 MiB row), so the reader also gets the message's fixed fields in front.
// Event mode: wait() then latest() (latency) or next() (throughput); poll mode: latest()
// (next()) in a loop until a new sequence number shows up.
#include <fmt/format.h>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <thread>
#include <unordered_set>

#include "bus/publisher.hpp"
#include "bus/segment.hpp"
#include "bus/subscriber.hpp"
#include "msg/motion_field.hpp"
#include "msg/types.hpp"
#include "transports.hpp"

namespace tidal::bench {
namespace {

using namespace std::chrono_literals;
using msg::MotionField;

std::size_t floats_for(std::size_t payload_bytes) {
  return payload_bytes / sizeof(float);
}

std::string topic_of(const Run& run) {
  return "/bench/" + run.name;
}

class TidalSender final : public Sender {
 public:
  explicit TidalSender(const Run& run)
      : floats_(floats_for(run.payload_bytes)),
        publisher_(topic_of(run), {.trailing_capacity = floats_}) {}

  // The reader's subscriber is connected before it says it is ready.
  bool wait_for_reader(Control& /*control*/) override { return true; }

  bool send(std::uint64_t seq, bool fill, Control& control) override {
    bus::Loan<MotionField> field = publisher_.loan();
    if (!field) {
      control.fail("tidal publisher: loan() found every slot borrowed");
      return false;
    }
    field->displacement_mm.resize(floats_);
    auto* payload = reinterpret_cast<std::byte*>(field->displacement_mm.data());
    const std::size_t bytes = floats_ * sizeof(float);
    if (fill && filled_.insert(payload).second) std::memset(payload, 0x5a, bytes);
    field->header.seq = seq;
    write_tail(payload, bytes, seq);
    write_head(payload, seq);
    publisher_.publish(std::move(field));
    return true;
  }

 private:
  std::size_t floats_;
  bus::Publisher<MotionField> publisher_;
  std::unordered_set<const void*> filled_;  // slots written whole (in warm-up)
};

class TidalReceiver final : public Receiver {
 public:
  explicit TidalReceiver(const Run& run)
      : floats_(floats_for(run.payload_bytes)),
        mode_(run.mode),
        in_order_(run.measure == Measure::Throughput),
        subscriber_(topic_of(run)) {
    const auto deadline = std::chrono::steady_clock::now() + kReceiveTimeout;
    while (subscriber_.status() != bus::SubscriberStatus::Connected) {
      if (subscriber_.wait(1ms) == bus::WaitResult::Error)
        throw std::runtime_error("tidal reader: " + subscriber_.error());
      if (std::chrono::steady_clock::now() > deadline)
        throw std::runtime_error("tidal reader: not connected to " + topic_of(run) +
                                 " within the timeout");
    }
  }

  bool receive(Received& out, Control& control) override {
    Spin spin(control, kReceiveTimeout);
    while (true) {
      bus::Sample<MotionField> field = in_order_ ? subscriber_.next() : subscriber_.latest();
      if (field && field.seq() != last_seq_) return take(field, out);
      if (mode_ == Mode::Event) {
        if (subscriber_.wait(100ms) == bus::WaitResult::Error) {
          control.fail("tidal reader: " + subscriber_.error());
          return false;
        }
        if (control.failed.load() != 0) return false;
        if (spin.expired()) break;
      } else if (!spin.again()) {
        if (spin.expired()) break;
        return false;
      }
    }
    control.fail("tidal reader: no message within the timeout");
    return false;
  }

 private:
  // Reads the head and tail of the payload while the sample is borrowed; the harness checks
  // the numbers (the message's own header.seq too: its first cache line).
  bool take(const bus::Sample<MotionField>& field, Received& out) {
    last_seq_ = field.seq();
    if (field->displacement_mm.size() != floats_) {
      out.seq = out.tail_seq = ~std::uint64_t{0};
      return true;
    }
    read_payload(reinterpret_cast<const std::byte*>(field->displacement_mm.data()),
                 floats_ * sizeof(float), out);
    if (field->header.seq != out.seq) out.seq = ~std::uint64_t{0};
    return true;
  }

  std::size_t floats_;
  Mode mode_;
  bool in_order_;
  bus::Subscriber<MotionField> subscriber_;
  std::uint64_t last_seq_ = 0;  // the bus's sequence number of the last sample taken
};

class TidalTransport final : public Transport {
 public:
  std::string_view name() const override { return "tidal"; }
  // Twice round the slots the publisher rotates through (its default slot count).
  std::uint64_t warmup(std::size_t payload_bytes) const override {
    const std::size_t slot_bytes = tidal_fixed_bytes() + floats_for(payload_bytes) * sizeof(float);
    return 2 * bus::default_slot_count(slot_bytes) + 2;
  }
  std::unique_ptr<Sender> open_sender(const Run& run) override {
    return std::make_unique<TidalSender>(run);
  }
  std::unique_ptr<Receiver> open_receiver(const Run& run) override {
    return std::make_unique<TidalReceiver>(run);
  }
};

}  // namespace

std::size_t tidal_fixed_bytes() {
  return msg::trailing_offset(sizeof(MotionField));
}

std::unique_ptr<Transport> make_tidal_transport() {
  return std::make_unique<TidalTransport>();
}

}  // namespace tidal::bench
