// The layout of one topic's shared-memory segment, and its mapping.
//
//   SegmentHeader, history ring | ReaderTable | slots (SlotHeader + payload, each)
//   written by the publisher    | by readers  | by the publisher
//
// Each part starts on a page, so readers map the publisher's parts read-only: a faulty reader
// cannot corrupt a topic. One writer, any number of readers, no lock on the data path. A
// reader borrows a slot by setting its bit in its ReaderEntry and then checking the slot
// still holds the sequence it wants; the writer claims a slot by marking it kWriting and then
// checking no reader's bit is set (both sequentially consistent, so one sees the other). A
// borrowed slot is therefore never overwritten.
//
// Liveness is the kernel's: the publisher and each reader entry hold an OFD lock on one byte
// of the segment file (byte 0, and 1 + r for reader r), which the kernel drops when the
// holder's last descriptor of it closes, at its death too, whatever PID namespace it is in.
// Claiming a role is taking its lock; a free lock behind an entry that names an owner means
// its owner died, and whoever takes the lock next cleans the entry up (a cleaner that dies
// drops the lock in turn, so the clean-up is redone). Nothing is guessed from /proc.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "bus/process.hpp"

namespace tidal::bus {

inline constexpr std::uint64_t kSegmentMagic = 0x5355424c41444954;  // "TIDALBUS"
inline constexpr std::uint32_t kLayoutVersion = 2;
inline constexpr std::uint32_t kMaxReaders = 64;
inline constexpr std::uint32_t kMaxSlots = 4096;
inline constexpr std::uint32_t kSlotBits = 12;  // kMaxSlots == 1 << kSlotBits

// Slot states besides a sequence number (which starts at 1).
inline constexpr std::uint64_t kEmpty = 0;
inline constexpr std::uint64_t kWriting = ~std::uint64_t{0};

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

// Who holds a role's lock, for people and tools; written only by the lock's holder.
struct ProcessRecord {
  std::atomic<std::uint32_t> pid;
  std::atomic<std::uint64_t> pid_namespace;

  void store(const ProcessId& id);
  ProcessId load() const;
};

struct alignas(64) ReaderEntry {
  std::atomic<std::uint64_t> owner;  // 0 when free, else the token of the attachment holding it
  ProcessRecord process;
  std::atomic<std::uint64_t> borrowed[kMaxSlots / 64];  // bit s: this reader holds slot s
};

// The part readers write: their entries, and the bits the publisher scans.
struct ReaderTable {
  alignas(64) std::atomic<std::uint64_t> active;  // bit r: readers[r] is in use
  std::atomic<std::uint64_t> sleeping;            // bit r: readers[r] is in futex_wait
  // Set by the publisher when a borrowed slot was in its way; a waiting reader then looks
  // for dead readers (the publisher itself makes no system call to find out).
  std::atomic<std::uint32_t> reclaim_wanted;
  ReaderEntry readers[kMaxReaders];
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
  std::uint64_t readers_offset;
  std::uint64_t slots_offset;
  std::uint64_t created_ns;
  char type_name[96];
  char topic[112];

  alignas(64) ProcessRecord publisher;  // holder of the publisher lock (byte 0)
  std::atomic<std::uint32_t> retired;   // 1: replaced or removed; readers attach anew by name
  alignas(64) std::atomic<std::uint64_t> latest;  // pack_position of the newest; 0 before any
  std::atomic<std::uint32_t> wake_word;           // futex word, bumped on every publish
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

// How a segment is mapped: readers cannot write the publisher's parts.
enum class Access { Read, Write };

// One mapped segment, with its own open file description (and so its own locks). Created or
// opened by name; unmapped and unlocked when the last user lets go.
class Segment {
 public:
  // Creates the segment under a private name, takes its publisher lock and links it into place
  // only when complete, so nobody sees a half-written header. Returns nullptr if `path`
  // already exists (then open it). Throws Error when /dev/shm cannot hold it or the group in
  // TIDAL_GROUP does not exist.
  static std::shared_ptr<Segment> create(const std::string& path, const SegmentSpec& spec);
  // Opens and validates an existing segment. Returns nullptr with `problem` set when there is
  // no such file (problem stays empty) or when it is not a valid segment (problem says why).
  static std::shared_ptr<Segment> open(const std::string& path, Access access,
                                       std::string& problem);

  ~Segment();
  Segment(const Segment&) = delete;
  Segment& operator=(const Segment&) = delete;

  SegmentHeader& header() { return *header_; }
  const SegmentHeader& header() const { return *header_; }
  ReaderTable& readers() { return *readers_; }
  const ReaderTable& readers() const { return *readers_; }
  SlotHeader& slot(std::uint32_t index);
  std::byte* payload(std::uint32_t index) { return reinterpret_cast<std::byte*>(&slot(index) + 1); }
  std::atomic<std::uint64_t>& history(std::uint64_t seq);
  const std::string& path() const { return path_; }

  // The publisher role. Taking it fails while a live process (any namespace) holds it.
  bool try_lock_publisher();
  bool publisher_alive() const;
  // Takes a free reader entry, or one whose owner died (cleaning it), for the attachment
  // `token` (non-zero); returns its index, or -1 when all are held by live readers.
  int claim_reader_entry(std::uint64_t token);
  // Gives entry `r` back if `token` still holds it (never another's: a forked child's copy of
  // a subscriber leaves its parent's entry alone).
  void release_reader_entry(std::uint32_t r, std::uint64_t token);
  // Frees the entries of readers whose process is gone, with their borrows; returns how many.
  std::uint32_t reclaim_dead_readers();
  // Entries in use, and those of them whose owner is gone (a system call per entry in use).
  std::uint32_t reader_count() const;
  std::uint32_t dead_reader_count() const;
  bool reader_alive(std::uint32_t r) const;

  // True while `path` still names this segment's file (not removed or replaced).
  bool is_linked() const;
  // Marks the segment retired, wakes its readers, and removes its file if it still names it.
  void retire();

 private:
  Segment(std::string path, int fd, void* base, std::size_t bytes);
  bool try_lock_reader(std::uint32_t r);
  void clean_reader_entry(std::uint32_t r);
  std::string path_;
  int fd_;
  SegmentHeader* header_;
  ReaderTable* readers_;
  std::size_t bytes_;
  // Locks this descriptor holds: the kernel does not report a descriptor's own locks to it.
  bool holds_publisher_ = false;
  int holds_reader_ = -1;
};

// True for a file that starts like a Tidal segment but is not a valid one (truncated, another
// layout version) and whose publisher lock nobody holds: safe for `tidal doctor` to remove.
bool is_damaged_segment_file(const std::string& path);

}  // namespace tidal::bus
