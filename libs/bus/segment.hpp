// The layout of one topic's shared-memory segment, and its mapping.
//
//   SegmentHeader | history ring (slot_count words) | slots (SlotHeader + payload, each)
//
// One writer, any number of readers, no lock. A reader borrows a slot by setting its bit in
// its ReaderEntry and then checking the slot still holds the sequence it wants; the writer
// claims a slot by marking it kWriting and then checking no reader's bit is set (both with
// sequentially consistent operations, so at least one of them sees the other). A borrowed
// slot is therefore never overwritten, and a reader that dies leaves only bits in its own
// entry, which whoever finds its owner dead clears.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "bus/process.hpp"

namespace tidal::bus {

inline constexpr std::uint64_t kSegmentMagic = 0x5355424c41444954;  // "TIDALBUS"
inline constexpr std::uint32_t kLayoutVersion = 1;
inline constexpr std::uint32_t kMaxReaders = 64;
inline constexpr std::uint32_t kMaxSlots = 4096;
inline constexpr std::uint32_t kSlotBits = 12;  // kMaxSlots == 1 << kSlotBits

// Slot states besides a sequence number (which starts at 1).
inline constexpr std::uint64_t kEmpty = 0;
inline constexpr std::uint64_t kWriting = ~std::uint64_t{0};
// An Owner value that marks an entry being reclaimed (no process has it).
inline constexpr Owner kReclaiming = ~Owner{0};

// latest and history words pack a sequence number with the slot that holds it.
constexpr std::uint64_t pack_position(std::uint64_t seq, std::uint32_t slot) {
  return (seq << kSlotBits) | slot;
}
constexpr std::uint64_t seq_of(std::uint64_t position) {
  return position >> kSlotBits;
}
constexpr std::uint32_t slot_of(std::uint64_t position) {
  return static_cast<std::uint32_t>(position & (kMaxSlots - 1));
}

struct alignas(64) ReaderEntry {
  std::atomic<Owner> owner;                             // kNoOwner when free
  std::atomic<std::uint64_t> borrowed[kMaxSlots / 64];  // bit s: this reader holds slot s
};

struct alignas(64) SlotHeader {
  std::atomic<std::uint64_t> seq;  // kEmpty, kWriting, or the sequence number it holds
  std::uint64_t publish_ns;        // CLOCK_REALTIME when published
  std::uint64_t payload_bytes;     // bytes of the message, trailing elements included
};

struct SegmentHeader {
  // Written by the creator before the segment is linked into place; constant afterwards.
  std::uint64_t magic;
  std::uint32_t layout_version;
  std::uint32_t slot_count;
  std::uint64_t segment_bytes;
  std::uint64_t schema_hash;
  std::uint64_t message_bytes;           // sizeof the message struct
  std::uint64_t trailing_capacity;       // trailing elements each slot has room for
  std::uint64_t trailing_element_bytes;  // 0 for messages without a trailing array
  std::uint64_t slot_stride;             // bytes from one SlotHeader to the next
  std::uint64_t history_offset;          // from the segment's start
  std::uint64_t slots_offset;
  std::uint64_t created_ns;
  char type_name[96];
  char topic[112];

  alignas(64) std::atomic<Owner> publisher;
  std::atomic<std::uint32_t> retired;  // 1: replaced or removed; readers attach anew by name
  alignas(64) std::atomic<std::uint64_t> latest;  // pack_position of the newest; 0 before any
  std::atomic<std::uint32_t> wake_word;           // futex word, bumped on every publish
  alignas(64) std::atomic<std::uint64_t> active_readers;  // bit r: readers[r] is in use
  std::atomic<std::uint64_t> sleeping_readers;            // bit r: readers[r] is in futex_wait
  ReaderEntry readers[kMaxReaders];
};

// What a publisher asks for when it creates a segment.
struct SegmentSpec {
  std::string topic;
  std::string type_name;
  std::uint64_t schema_hash = 0;
  std::uint64_t message_bytes = 0;
  std::uint64_t trailing_capacity = 0;
  std::uint64_t trailing_element_bytes = 0;
  std::uint32_t slot_count = 0;

  std::uint64_t payload_capacity() const;  // bytes one slot's payload has room for
};

// Slots for a payload of that size when the publisher does not say: 6 to 256, ~64 MiB a topic.
std::uint32_t default_slot_count(std::uint64_t payload_bytes);

// One mapped segment. Created or opened by name; unmapped when the last user lets go.
class Segment {
 public:
  // Creates the segment under a private name and links it into place only when complete, so
  // nobody sees a half-written header. Returns nullptr if `path` already exists (then open it).
  // Throws Error when /dev/shm cannot hold it or the group in TIDAL_GROUP does not exist.
  static std::shared_ptr<Segment> create(const std::string& path, const SegmentSpec& spec);
  // Opens and validates an existing segment. Returns nullptr with `problem` set when there is
  // no such file (problem stays empty) or when it is not a valid segment (problem says why).
  static std::shared_ptr<Segment> open(const std::string& path, std::string& problem);

  ~Segment();
  Segment(const Segment&) = delete;
  Segment& operator=(const Segment&) = delete;

  SegmentHeader& header() { return *header_; }
  const SegmentHeader& header() const { return *header_; }
  SlotHeader& slot(std::uint32_t index);
  std::byte* payload(std::uint32_t index) { return reinterpret_cast<std::byte*>(&slot(index) + 1); }
  std::atomic<std::uint64_t>& history(std::uint64_t seq);
  const std::string& path() const { return path_; }

  // Frees the entries of readers whose process is gone, with their borrows; returns how many.
  std::uint32_t reclaim_dead_readers();
  // Readers whose entry is in use, and those of them whose process is gone.
  std::uint32_t reader_count() const;
  // True while `path` still names this segment's file (not removed or replaced).
  bool is_linked() const;
  // Marks the segment retired, wakes its readers, and removes its file if it still names it.
  void retire();

 private:
  Segment(std::string path, int fd, void* base, std::size_t bytes);
  std::string path_;
  int fd_;
  SegmentHeader* header_;
  std::size_t bytes_;
};

std::uint64_t realtime_ns();

}  // namespace tidal::bus
