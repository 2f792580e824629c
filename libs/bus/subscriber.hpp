// Reading a shared-memory topic: borrow the newest sample, or read every sample in order.
//
//   bus::Subscriber<msg::MotionField> fields{"/model/field"};
//   if (auto field = fields.latest()) {      // borrowed: the publisher won't overwrite it
//     render(field->size, field->displacement_mm.data());   // zero-copy view
//   }                                        // returned here
//
// A subscriber may come before its publisher: it attaches when the topic appears, and again
// when a new publisher replaces the topic. A late subscriber gets the last sample (latched).
// The topic is renamed by TIDAL_REMAP and TIDAL_NAMESPACE as a publisher's is (names.hpp).
// A Subscriber and its Samples belong to one thread; a Sample may outlive its Subscriber.
// Nothing here throws after construction; failures are a state (status(), error()).
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "bus/segment.hpp"
#include "msg/descriptor.hpp"

namespace tidal::bus {

class Attachment;

// A borrowed, read-only sample. Its slot goes back to the publisher when it is destroyed.
class RawSample {
 public:
  RawSample() = default;
  RawSample(RawSample&& other) noexcept { *this = std::move(other); }
  RawSample& operator=(RawSample&& other) noexcept;
  ~RawSample();

  explicit operator bool() const { return data_ != nullptr; }
  const std::byte* data() const { return data_; }
  std::size_t size_bytes() const { return size_bytes_; }  // message and trailing elements
  std::uint64_t seq() const { return seq_; }              // 1, 2, ... per publisher lifetime
  std::uint64_t publish_ns() const { return publish_ns_; }
  // Samples skipped just before this one by next() (the reader fell behind by that many).
  std::uint64_t missed_before() const { return missed_before_; }

 private:
  friend class RawSubscriber;
  std::shared_ptr<Attachment> attachment_;
  const std::byte* data_ = nullptr;
  std::size_t size_bytes_ = 0;
  std::uint64_t seq_ = 0;
  std::uint64_t publish_ns_ = 0;
  std::uint64_t missed_before_ = 0;
  std::uint32_t slot_ = 0;
};

enum class SubscriberStatus {
  NoPublisher,     // the topic does not exist (yet)
  Connected,       // attached to the topic's segment
  SchemaMismatch,  // the topic carries another type: error() names both
  Broken,          // the file is not a valid segment, or no reader entry is free: see error()
};

// What wait() ended with.
enum class WaitResult { Ready, Timeout, Error };

// The subscriber of any message type. With a descriptor, it attaches only to topics of that
// schema; without one (tools), to any, and type_name()/schema_hash() say what it carries.
class RawSubscriber {
 public:
  explicit RawSubscriber(std::string topic, const msg::Descriptor* expected = nullptr);
  ~RawSubscriber();
  RawSubscriber(const RawSubscriber&) = delete;
  RawSubscriber& operator=(const RawSubscriber&) = delete;

  // The newest sample, borrowed; empty before the first publish or while not connected.
  RawSample latest();
  // The sample after the last one this subscriber returned, in order; empty when there is
  // none yet. Samples the publisher overwrote meanwhile are counted in missed_before().
  RawSample next();
  // Sleeps until a sample newer than the last one returned exists, without polling (futex),
  // or the publisher appears with one. Error: see status().
  WaitResult wait(std::chrono::nanoseconds timeout);

  SubscriberStatus status() const { return status_; }
  const std::string& error() const { return error_; }
  const std::string& topic() const { return topic_; }
  // Total samples next() skipped since construction.
  std::uint64_t missed() const { return missed_; }
  // What the attached topic carries; empty / 0 while not connected.
  std::string_view type_name() const;
  std::uint64_t schema_hash() const;
  std::size_t trailing_capacity() const;

 private:
  bool connect();  // true when connected (attaching now if needed)
  void disconnect();
  RawSample next_in_segment();
  bool borrow(std::uint32_t slot, std::uint64_t seq, bool patient);
  RawSample make_sample(std::uint32_t slot, std::uint64_t seq, std::uint64_t missed);
  bool wait_for_topic(std::chrono::steady_clock::time_point deadline);
  void reclaim_if_wanted();

  std::string topic_;
  std::string path_;
  const msg::Descriptor* expected_;
  std::shared_ptr<Attachment> attachment_;
  std::shared_ptr<Segment> rejected_;  // a segment we cannot read, kept until it is retired
  SubscriberStatus status_ = SubscriberStatus::NoPublisher;
  std::string error_;
  std::uint64_t last_seq_ = 0;
  std::uint64_t pending_missed_ = 0;
  std::uint64_t missed_ = 0;
  std::uint64_t constructed_ns_;
  int inotify_fd_ = -1;
  std::chrono::steady_clock::time_point
      last_reclaim_{};  // when wait() last looked for dead readers
};

template <typename T>
class Sample {
 public:
  Sample() = default;
  explicit Sample(RawSample raw) : raw_(std::move(raw)) {}
  explicit operator bool() const { return static_cast<bool>(raw_); }
  const T* operator->() const { return get(); }
  const T& operator*() const { return *get(); }
  const T* get() const { return reinterpret_cast<const T*>(raw_.data()); }
  std::uint64_t seq() const { return raw_.seq(); }
  std::uint64_t publish_ns() const { return raw_.publish_ns(); }
  std::uint64_t missed_before() const { return raw_.missed_before(); }

 private:
  RawSample raw_;
};

template <typename T>
class Subscriber {
 public:
  explicit Subscriber(std::string topic) : raw_(std::move(topic), &T::descriptor()) {}
  Sample<T> latest() { return Sample<T>(raw_.latest()); }
  Sample<T> next() { return Sample<T>(raw_.next()); }
  WaitResult wait(std::chrono::nanoseconds timeout) { return raw_.wait(timeout); }
  SubscriberStatus status() const { return raw_.status(); }
  const std::string& error() const { return raw_.error(); }
  std::uint64_t missed() const { return raw_.missed(); }
  const std::string& topic() const { return raw_.topic(); }

 private:
  RawSubscriber raw_;
};

}  // namespace tidal::bus
