#include "bus/publisher.hpp"

#include <fmt/format.h>
#include <cstring>
#include <thread>

#include "base/clock.hpp"
#include "bus/error.hpp"
#include "bus/futex.hpp"
#include "bus/names.hpp"

namespace tidal::bus {

RawLoan& RawLoan::operator=(RawLoan&& other) noexcept {
  if (this != &other) {
    if (owner_ != nullptr) owner_->give_back(slot_);
    owner_ = std::exchange(other.owner_, nullptr);
    slot_ = other.slot_;
    data_ = std::exchange(other.data_, nullptr);
  }
  return *this;
}

RawLoan::~RawLoan() {
  if (owner_ != nullptr) owner_->give_back(slot_);
}

RawPublisher::RawPublisher(std::string topic, const msg::Descriptor& type, PublisherOptions options)
    : topic_(std::move(topic)), type_(type) {
  if (std::string problem = topic_error(topic_); !problem.empty())
    throw Error(fmt::format("cannot publish on '{}': {}", topic_, problem));
  topic_ = mapped_topic(topic_);  // TIDAL_REMAP, TIDAL_NAMESPACE
  if (std::string problem = topic_error(topic_); !problem.empty())
    throw Error(fmt::format("cannot publish on '{}' (TIDAL_NAMESPACE): {}", topic_, problem));
  if (type.trailing != nullptr && options.trailing_capacity == 0)
    throw Error(
        fmt::format("cannot publish {} on {}: it ends in the array '{}', so say how many "
                    "elements a sample holds (PublisherOptions::trailing_capacity)",
                    type.name, topic_, type.trailing->name));
  spec_.topic = topic_;
  spec_.type_name = std::string(type.type_name);
  spec_.schema_hash = type.schema_hash;
  spec_.message_bytes = type.size;
  if (type.trailing != nullptr) {
    spec_.trailing_capacity = options.trailing_capacity;
    spec_.trailing_element_bytes = type.trailing->element_bytes;
  }
  spec_.slot_count =
      options.slots != 0 ? options.slots : default_slot_count(spec_.payload_capacity());
  attach_or_create();
  loaned_.assign(spec_.slot_count, 0);
}

// Creates the segment, or takes over the one a dead publisher of the same layout left (its
// readers stay attached and the sequence goes on); a segment of another layout, or one left
// retired, is replaced.
void RawPublisher::attach_or_create() {
  const std::string path = segment_path(topic_);
  for (int attempt = 0; attempt < 100; ++attempt) {
    if (auto created = Segment::create(path, spec_)) {
      segment_ = std::move(created);
      return;
    }
    std::string problem;
    auto existing = Segment::open(path, Access::Write, problem);
    if (!existing) {
      if (!problem.empty()) throw Error(fmt::format("cannot publish on {}: {}", topic_, problem));
      continue;  // removed meanwhile: create it again
    }
    SegmentHeader& h = existing->header();
    // The lock is the claim: the kernel gives it to one process, and takes it back at death.
    if (!existing->try_lock_publisher()) {
      if (h.retired.load() != 0) {  // its publisher is leaving: its file goes in a moment
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        continue;
      }
      throw Error(
          fmt::format("cannot publish on {}: {} already publishes it (one publisher per "
                      "topic); stop it, or use another TIDAL_DOMAIN",
                      topic_, describe(h.publisher.load())));
    }
    const bool same_layout = h.schema_hash == spec_.schema_hash &&
                             h.message_bytes == spec_.message_bytes &&
                             h.trailing_capacity == spec_.trailing_capacity &&
                             h.trailing_element_bytes == spec_.trailing_element_bytes &&
                             h.slot_count == spec_.slot_count;
    if (!same_layout || h.retired.load() != 0) {
      existing->retire();  // removes the name if it still is this file's; then create anew
      continue;
    }
    h.publisher.store(self_process());
    // Slots the dead publisher had loaned hold nothing anyone can read.
    for (std::uint32_t s = 0; s < h.slot_count; ++s) {
      std::uint64_t writing = kWriting;
      existing->slot(s).seq.compare_exchange_strong(writing, kEmpty);
    }
    existing->reclaim_dead_readers();
    last_seq_ = seq_of(h.latest.load());
    segment_ = std::move(existing);
    return;
  }
  throw Error(
      fmt::format("cannot publish on {}: {} keeps changing; is another publisher "
                  "restarting in a loop?",
                  topic_, path));
}

RawPublisher::~RawPublisher() {
  if (segment_) segment_->retire();
}

bool RawPublisher::borrowed_by_any_reader(std::uint32_t slot) const {
  const ReaderTable& table = segment_->readers();
  const std::uint64_t bit = std::uint64_t{1} << (slot % 64);
  std::uint64_t active = table.active.load();
  while (active != 0) {
    int r = __builtin_ctzll(active);
    active &= active - 1;
    if (table.readers[r].borrowed[slot / 64].load() & bit) return true;
  }
  return false;
}

// No system call on this path: a borrowed slot in the way only raises a flag for the readers,
// who look for dead ones when they next wait. Only when every slot is held does the publisher
// look itself, at most every 100 ms.
RawLoan RawPublisher::loan() {
  SegmentHeader& h = segment_->header();
  ReaderTable& table = segment_->readers();
  for (int round = 0; round < 2; ++round) {
    const std::uint64_t latest = h.latest.load(std::memory_order_relaxed);
    for (std::uint32_t tried = 0; tried < spec_.slot_count; ++tried) {
      const std::uint32_t s = next_slot_;
      next_slot_ = next_slot_ + 1 == spec_.slot_count ? 0 : next_slot_ + 1;
      if (loaned_[s] || (latest != 0 && slot_of(latest) == s)) continue;
      if (borrowed_by_any_reader(s)) {
        if (table.reclaim_wanted.load(std::memory_order_relaxed) == 0)
          table.reclaim_wanted.store(1, std::memory_order_relaxed);
        continue;
      }
      // Mark, then look for borrows once more: a reader that borrowed meanwhile either sees
      // the mark (and lets go) or its bit is seen here (and the slot is left to it).
      auto& seq = segment_->slot(s).seq;
      const std::uint64_t previous = seq.load();
      seq.store(kWriting);
      if (borrowed_by_any_reader(s)) {
        seq.store(previous);
        continue;
      }
      loaned_[s] = 1;
      std::byte* data = segment_->payload(s);
      // The .msg defaults (not the trailing elements: those are the writer's to fill).
      if (type_.default_message != nullptr)
        std::memcpy(data, type_.default_message, spec_.message_bytes);
      else
        std::memset(data, 0, spec_.message_bytes);
      if (type_.trailing != nullptr) {
        const auto capacity = static_cast<std::uint32_t>(spec_.trailing_capacity);
        std::memcpy(data + type_.trailing->offset + sizeof(std::uint32_t), &capacity,
                    sizeof capacity);
      }
      return RawLoan(this, s, data);
    }
    // Every slot is held. Readers that died keep theirs until someone looks: look now.
    const auto now = std::chrono::steady_clock::now();
    if (now - last_reclaim_ < std::chrono::milliseconds(100)) break;
    last_reclaim_ = now;
    if (segment_->reclaim_dead_readers() == 0) break;
  }
  return {};
}

void RawPublisher::give_back(std::uint32_t slot) {
  segment_->slot(slot).seq.store(kEmpty);
  loaned_[slot] = 0;
}

std::uint64_t RawPublisher::publish(RawLoan&& loan) {
  if (!loan || loan.owner_ != this) return 0;
  const std::uint32_t s = loan.slot_;
  loan.owner_ = nullptr;
  loan.data_ = nullptr;
  loaned_[s] = 0;

  SegmentHeader& h = segment_->header();
  SlotHeader& slot = segment_->slot(s);
  std::uint64_t bytes = spec_.message_bytes;
  if (type_.trailing != nullptr) {
    std::uint32_t count = 0;
    std::memcpy(&count, segment_->payload(s) + type_.trailing->offset, sizeof count);
    if (count > spec_.trailing_capacity) {  // size_ written by hand past the capacity
      count = static_cast<std::uint32_t>(spec_.trailing_capacity);
      std::memcpy(segment_->payload(s) + type_.trailing->offset, &count, sizeof count);
    }
    bytes = msg::trailing_offset(spec_.message_bytes) + count * spec_.trailing_element_bytes;
  }
  const std::uint64_t seq = ++last_seq_;
  slot.publish_ns = realtime_ns();
  slot.payload_bytes = bytes;
  slot.seq.store(seq, std::memory_order_release);
  segment_->history(seq).store(pack_position(seq, s), std::memory_order_release);
  h.latest.store(pack_position(seq, s));
  h.wake_word.fetch_add(1);
  if (segment_->readers().sleeping.load() != 0) futex_wake_all(h.wake_word);
  return seq;
}

}  // namespace tidal::bus
