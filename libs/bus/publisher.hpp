// Publishing on a shared-memory topic: loan a slot, fill it in place, publish it.
//
//   bus::Publisher<msg::SurrogateSample> surrogate{"/breathing/surrogate"};
//   auto sample = surrogate.loan();     // a slot in shared memory, ours until published
//   sample->volume_ml = v;
//   surrogate.publish(std::move(sample));
//
// One publisher per topic and domain: a second one, in any process, is refused while the
// first lives. A publisher that died is taken over by the next one, whose readers go on.
// The topic is renamed by TIDAL_REMAP and TIDAL_NAMESPACE (names.hpp: how a launcher renames
// a process's topics); topic() is the name on the bus.
// A Publisher, and its loans, belong to one thread. Only the constructor throws.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <string>
#include <utility>
#include <vector>

#include "bus/segment.hpp"
#include "msg/descriptor.hpp"
#include "msg/types.hpp"

namespace tidal::bus {

struct PublisherOptions {
  // Samples the topic keeps (latest, borrowed, in flight, and history for next()).
  // 0: 6 to 256, about 64 MiB a topic (default_slot_count).
  std::uint32_t slots = 0;
  // Elements of the message's trailing array (e.g. 3·n³ floats of a MotionField) that every
  // sample has room for. Required for messages with a trailing array, ignored otherwise.
  std::size_t trailing_capacity = 0;
};

class RawPublisher;

// A slot loaned for writing. Unpublished, it goes back to the topic when destroyed.
class RawLoan {
 public:
  RawLoan() = default;
  RawLoan(RawLoan&& other) noexcept { *this = std::move(other); }
  RawLoan& operator=(RawLoan&& other) noexcept;
  ~RawLoan();

  explicit operator bool() const { return data_ != nullptr; }
  std::byte* data() const { return data_; }

 private:
  friend class RawPublisher;
  RawLoan(RawPublisher* owner, std::uint32_t slot, std::byte* data)
      : owner_(owner), slot_(slot), data_(data) {}
  RawPublisher* owner_ = nullptr;
  std::uint32_t slot_ = 0;
  std::byte* data_ = nullptr;
};

// The publisher of any message type, given its descriptor (tools use it by type name).
class RawPublisher {
 public:
  // Creates the topic's segment, or takes over the one a dead publisher left. Throws Error
  // when the topic name is invalid, another live process publishes it (naming its pid), or
  // shared memory cannot hold it.
  RawPublisher(std::string topic, const msg::Descriptor& type, PublisherOptions options = {});
  // Removes the topic: readers keep the samples they hold and wait for a new publisher.
  ~RawPublisher();
  RawPublisher(const RawPublisher&) = delete;
  RawPublisher& operator=(const RawPublisher&) = delete;

  // A message with its .msg defaults and trailing capacity set. Empty when every slot is borrowed
  // or loaned (readers hold too many samples): never waits for readers.
  RawLoan loan();
  // Makes the loaned sample the topic's newest and wakes waiting readers. Returns its
  // sequence number, or 0 for an empty loan.
  std::uint64_t publish(RawLoan&& loan);

  const std::string& topic() const { return topic_; }
  const msg::Descriptor& type() const { return type_; }
  std::uint64_t published() const { return last_seq_; }
  std::size_t trailing_capacity() const { return spec_.trailing_capacity; }
  std::uint32_t slot_count() const { return spec_.slot_count; }

 private:
  friend class RawLoan;
  void give_back(std::uint32_t slot);
  bool borrowed_by_any_reader(std::uint32_t slot) const;
  void attach_or_create();

  std::string topic_;
  const msg::Descriptor& type_;
  SegmentSpec spec_;
  std::shared_ptr<Segment> segment_;
  std::vector<std::uint8_t> loaned_;  // per slot: 1 while loaned by us
  std::uint32_t next_slot_ = 0;
  std::uint64_t last_seq_ = 0;
  std::chrono::steady_clock::time_point
      last_reclaim_{};  // when loan() last looked for dead readers
};

// A slot of a typed topic, loaned for writing.
template <typename T>
class Loan {
 public:
  Loan() = default;
  explicit operator bool() const { return static_cast<bool>(raw_); }
  T* operator->() const { return get(); }
  T& operator*() const { return *get(); }
  T* get() const { return reinterpret_cast<T*>(raw_.data()); }

 private:
  template <typename>
  friend class Publisher;
  explicit Loan(RawLoan raw) : raw_(std::move(raw)) {}
  RawLoan raw_;
};

template <typename T>
class Publisher {
 public:
  explicit Publisher(std::string topic, PublisherOptions options = {})
      : raw_(std::move(topic), T::descriptor(), options) {}

  // A default-constructed T in shared memory (trailing capacity set); empty when every slot
  // is borrowed.
  Loan<T> loan() {
    RawLoan raw = raw_.loan();
    if (!raw) return {};
    new (raw.data()) T();
    if (const msg::Field* trailing = T::descriptor().trailing) {  // the raw loan had set it
      auto* array = reinterpret_cast<msg::TrailingArray<std::byte>*>(raw.data() + trailing->offset);
      array->capacity_ = static_cast<std::uint32_t>(raw_.trailing_capacity());
    }
    return Loan<T>(std::move(raw));
  }
  std::uint64_t publish(Loan<T>&& loan) { return raw_.publish(std::move(loan.raw_)); }
  // Copies a message without a trailing array into a slot and publishes it; 0 when no slot
  // was free or the message has a trailing array (loan those and fill them in place).
  std::uint64_t publish(const T& message) {
    if (T::descriptor().trailing != nullptr) return 0;
    Loan<T> slot = loan();
    if (!slot) return 0;
    *slot = message;
    return publish(std::move(slot));
  }

  const std::string& topic() const { return raw_.topic(); }
  std::uint64_t published() const { return raw_.published(); }

 private:
  RawPublisher raw_;
};

}  // namespace tidal::bus
