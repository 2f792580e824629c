#include "bus/segment.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <grp.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <algorithm>
#include <cerrno>
#include <cstring>

#include "base/clock.hpp"
#include "bus/error.hpp"
#include "bus/futex.hpp"
#include "bus/names.hpp"

namespace tidal::bus {
namespace {

constexpr std::uint64_t kPage = 4096;
constexpr off_t kPublisherLockByte = 0;
constexpr off_t reader_lock_byte(std::uint32_t r) {
  return 1 + static_cast<off_t>(r);
}

// OFD locks (F_OFD_*) belong to the open file description, not to the process: the kernel
// drops them when the last descriptor of it closes, and they work across PID namespaces.
bool try_lock_byte(int fd, off_t byte) {
  struct flock lock {};
  lock.l_type = F_WRLCK;
  lock.l_whence = SEEK_SET;
  lock.l_start = byte;
  lock.l_len = 1;
  return ::fcntl(fd, F_OFD_SETLK, &lock) == 0;
}

void unlock_byte(int fd, off_t byte) {
  struct flock lock {};
  lock.l_type = F_UNLCK;
  lock.l_whence = SEEK_SET;
  lock.l_start = byte;
  lock.l_len = 1;
  ::fcntl(fd, F_OFD_SETLK, &lock);
}

// True unless the kernel says nobody holds the byte: an error counts as held (alive).
bool byte_locked_elsewhere(int fd, off_t byte) {
  struct flock lock {};
  lock.l_type = F_WRLCK;
  lock.l_whence = SEEK_SET;
  lock.l_start = byte;
  lock.l_len = 1;
  if (::fcntl(fd, F_OFD_GETLK, &lock) != 0) return true;
  return lock.l_type != F_UNLCK;
}

constexpr std::uint64_t round_up(std::uint64_t value, std::uint64_t to) {
  return (value + to - 1) / to * to;
}

// Group and mode of new segments: owner only, or owner and TIDAL_GROUP.
void apply_permissions(int fd, const std::string& path) {
  const char* group = std::getenv("TIDAL_GROUP");
  if (group == nullptr || *group == '\0') {
    ::fchmod(fd, 0600);
    return;
  }
  struct group* entry = ::getgrnam(group);
  if (entry == nullptr)
    throw Error(
        fmt::format("TIDAL_GROUP={} names no group on this machine; unset it or create "
                    "the group (groupadd {})",
                    group, group));
  if (::fchown(fd, static_cast<uid_t>(-1), entry->gr_gid) != 0)
    throw Error(fmt::format("cannot give {} to group {}: {}", path, group, std::strerror(errno)));
  ::fchmod(fd, 0660);
}

}  // namespace

void ProcessRecord::store(const ProcessId& id) {
  pid.store(id.pid, std::memory_order_relaxed);
  pid_namespace.store(id.pid_namespace, std::memory_order_relaxed);
}

ProcessId ProcessRecord::load() const {
  return {pid.load(std::memory_order_relaxed), pid_namespace.load(std::memory_order_relaxed)};
}

std::uint64_t SegmentSpec::payload_capacity() const {
  if (trailing_element_bytes == 0) return message_bytes;
  return round_up(message_bytes, 64) + trailing_capacity * trailing_element_bytes;
}

std::uint32_t default_slot_count(std::uint64_t payload_bytes) {
  constexpr std::uint64_t kBudget = 64ull << 20;
  std::uint64_t count = kBudget / std::max<std::uint64_t>(payload_bytes, 1);
  return static_cast<std::uint32_t>(std::clamp<std::uint64_t>(count, 6, 256));
}

Segment::Segment(std::string path, int fd, void* base, std::size_t bytes)
    : path_(std::move(path)),
      fd_(fd),
      header_(static_cast<SegmentHeader*>(base)),
      readers_(
          reinterpret_cast<ReaderTable*>(static_cast<std::byte*>(base) + header_->readers_offset)),
      bytes_(bytes) {}

Segment::~Segment() {
  ::munmap(header_, bytes_);
  ::close(fd_);  // drops every lock this descriptor holds
}

SlotHeader& Segment::slot(std::uint32_t index) {
  auto* base = reinterpret_cast<std::byte*>(header_) + header_->slots_offset;
  return *reinterpret_cast<SlotHeader*>(base + index * header_->slot_stride);
}

std::atomic<std::uint64_t>& Segment::history(std::uint64_t seq) {
  auto* ring = reinterpret_cast<std::atomic<std::uint64_t>*>(reinterpret_cast<std::byte*>(header_) +
                                                             header_->history_offset);
  return ring[seq % header_->slot_count];
}

std::shared_ptr<Segment> Segment::create(const std::string& path, const SegmentSpec& spec) {
  if (spec.slot_count < 3 || spec.slot_count > kMaxSlots)
    throw Error(fmt::format("topic {}: {} slots asked for; a topic has 3 to {} slots", spec.topic,
                            spec.slot_count, kMaxSlots));
  const std::uint64_t history_offset = round_up(sizeof(SegmentHeader), 64);
  const std::uint64_t readers_offset =
      round_up(history_offset + spec.slot_count * sizeof(std::uint64_t), kPage);
  const std::uint64_t slots_offset = round_up(readers_offset + sizeof(ReaderTable), kPage);
  const std::uint64_t stride = round_up(sizeof(SlotHeader) + spec.payload_capacity(), 64);
  const std::uint64_t bytes = slots_offset + stride * spec.slot_count;

  // A file without a name until it is complete (O_TMPFILE): nobody opens a half-written
  // header, and a creator that dies meanwhile leaves nothing behind.
  int fd = ::open(std::string(kShmDir).c_str(), O_TMPFILE | O_RDWR | O_CLOEXEC, 0600);
  if (fd < 0)
    throw Error(fmt::format("cannot create a segment in {} for topic {}: {}", kShmDir, spec.topic,
                            std::strerror(errno)));
  auto fail = [&](const std::string& what) {
    ::close(fd);
    throw Error(what);
  };
  try {
    apply_permissions(fd, path);
  } catch (const Error& e) {
    fail(e.what());
  }
  if (!try_lock_byte(fd, kPublisherLockByte))
    fail(
        fmt::format("cannot lock a segment in {} for topic {}: {} (Tidal needs open file "
                    "description locks, Linux 3.15 or later)",
                    kShmDir, spec.topic, std::strerror(errno)));
  // Allocate every page now: a full /dev/shm is an error here, not a SIGBUS mid-publish.
  if (int rc = ::posix_fallocate(fd, 0, static_cast<off_t>(bytes)); rc != 0)
    fail(
        fmt::format("cannot allocate {:.1f} MiB in {} for topic {}: {}; free space there or "
                    "ask for fewer slots",
                    bytes / 1048576.0, kShmDir, spec.topic, std::strerror(rc)));
  void* base = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  if (base == MAP_FAILED)
    fail(fmt::format("cannot map {} for topic {}: {}", path, spec.topic, std::strerror(errno)));

  auto* header = new (base) SegmentHeader{};  // fallocate zeroed the rest
  header->magic = kSegmentMagic;
  header->layout_version = kLayoutVersion;
  header->slot_count = spec.slot_count;
  header->segment_bytes = bytes;
  header->schema_hash = spec.schema_hash;
  header->message_bytes = spec.message_bytes;
  header->trailing_capacity = spec.trailing_capacity;
  header->trailing_element_bytes = spec.trailing_element_bytes;
  header->slot_stride = stride;
  header->history_offset = history_offset;
  header->readers_offset = readers_offset;
  header->slots_offset = slots_offset;
  header->created_ns = realtime_ns();
  std::snprintf(header->type_name, sizeof header->type_name, "%s", spec.type_name.c_str());
  std::snprintf(header->topic, sizeof header->topic, "%s", spec.topic.c_str());
  header->publisher.store(self_process());
  new (static_cast<std::byte*>(base) + readers_offset) ReaderTable{};

  // link() fails if the name exists: of two publishers starting together, one creates it.
  const std::string self = fmt::format("/proc/self/fd/{}", fd);
  int linked = ::linkat(AT_FDCWD, self.c_str(), AT_FDCWD, path.c_str(), AT_SYMLINK_FOLLOW);
  int link_errno = errno;
  if (linked != 0) {
    ::munmap(base, bytes);
    ::close(fd);
    if (link_errno == EEXIST) return nullptr;
    throw Error(fmt::format("cannot create {} for topic {}: {}", path, spec.topic,
                            std::strerror(link_errno)));
  }
  std::shared_ptr<Segment> segment(new Segment(path, fd, base, bytes));
  segment->holds_publisher_ = true;
  return segment;
}

namespace {

// Why the header at `base` (of a file of `size` bytes) is not a segment this build reads.
std::string header_problem(const SegmentHeader& h, std::uint64_t size) {
  if (h.magic != kSegmentMagic) return "no Tidal magic number";
  if (h.layout_version != kLayoutVersion)
    return fmt::format("layout version {}, this build reads {}", h.layout_version, kLayoutVersion);
  if (h.segment_bytes != size)
    return fmt::format("truncated: {} of {} bytes", size, h.segment_bytes);
  const bool consistent =
      h.slot_count >= 3 && h.slot_count <= kMaxSlots && h.history_offset >= sizeof(SegmentHeader) &&
      h.readers_offset >= h.history_offset + h.slot_count * 8 && h.readers_offset % kPage == 0 &&
      h.slots_offset >= h.readers_offset + sizeof(ReaderTable) && h.slots_offset % kPage == 0 &&
      h.slot_stride >= sizeof(SlotHeader) + h.message_bytes &&
      h.slots_offset + h.slot_stride * h.slot_count == size &&
      std::memchr(h.type_name, 0, sizeof h.type_name) != nullptr &&
      std::memchr(h.topic, 0, sizeof h.topic) != nullptr;
  return consistent ? "" : "inconsistent header";
}

}  // namespace

std::shared_ptr<Segment> Segment::open(const std::string& path, Access access,
                                       std::string& problem) {
  problem.clear();
  // Read-write even for readers: their entries are written, and a write lock needs it.
  int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK);
  if (fd < 0) {
    if (errno != ENOENT) problem = fmt::format("cannot open {}: {}", path, std::strerror(errno));
    return nullptr;
  }
  struct stat st {};
  ::fstat(fd, &st);
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    problem =
        fmt::format("{} is not a Tidal segment (not a regular file); it is not Tidal's", path);
    return nullptr;
  }
  const auto size = static_cast<std::uint64_t>(st.st_size);
  auto bad = [&](const std::string& why) -> std::shared_ptr<Segment> {
    std::uint64_t magic = 0;
    const bool ours =
        ::pread(fd, &magic, sizeof magic, 0) == sizeof magic && magic == kSegmentMagic;
    ::close(fd);
    problem = fmt::format("{} is not a Tidal segment ({}); {}", path, why,
                          ours ? "`tidal doctor --clean` removes it"
                               : "it is not Tidal's: remove it if nothing else uses it, or use "
                                 "another TIDAL_DOMAIN");
    return nullptr;
  };
  if (size < sizeof(SegmentHeader)) return bad(fmt::format("truncated: only {} bytes", size));
  const int protection = access == Access::Write ? PROT_READ | PROT_WRITE : PROT_READ;
  void* base = ::mmap(nullptr, size, protection, MAP_SHARED, fd, 0);
  if (base == MAP_FAILED) return bad(fmt::format("cannot map it: {}", std::strerror(errno)));
  const auto& h = *static_cast<const SegmentHeader*>(base);
  std::string why = header_problem(h, size);
  // Readers write only their table: the header, history and slots stay read-only to them.
  if (why.empty() && access == Access::Read &&
      ::mprotect(static_cast<std::byte*>(base) + h.readers_offset,
                 h.slots_offset - h.readers_offset, PROT_READ | PROT_WRITE) != 0)
    why = fmt::format("cannot map its reader table writable: {}", std::strerror(errno));
  if (!why.empty()) {
    ::munmap(base, size);
    return bad(why);
  }
  return std::shared_ptr<Segment>(new Segment(path, fd, base, size));
}

bool is_damaged_segment_file(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC | O_NOFOLLOW | O_NONBLOCK);
  if (fd < 0) return false;
  struct stat st {};
  std::uint64_t magic = 0;
  const bool ours = ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) &&
                    ::pread(fd, &magic, sizeof magic, 0) == sizeof magic && magic == kSegmentMagic;
  const bool unused = ours && !byte_locked_elsewhere(fd, kPublisherLockByte);
  ::close(fd);
  return unused;
}

bool Segment::try_lock_publisher() {
  if (!holds_publisher_) holds_publisher_ = try_lock_byte(fd_, kPublisherLockByte);
  return holds_publisher_;
}

bool Segment::publisher_alive() const {
  return holds_publisher_ || byte_locked_elsewhere(fd_, kPublisherLockByte);
}

bool Segment::try_lock_reader(std::uint32_t r) {
  return static_cast<int>(r) != holds_reader_ && try_lock_byte(fd_, reader_lock_byte(r));
}

bool Segment::reader_alive(std::uint32_t r) const {
  return static_cast<int>(r) == holds_reader_ || byte_locked_elsewhere(fd_, reader_lock_byte(r));
}

// With entry r's lock held by us: no borrows, no bits, free.
void Segment::clean_reader_entry(std::uint32_t r) {
  ReaderEntry& entry = readers_->readers[r];
  for (auto& word : entry.borrowed) word.store(0);
  readers_->sleeping.fetch_and(~(std::uint64_t{1} << r));
  readers_->active.fetch_and(~(std::uint64_t{1} << r));
  entry.process.store({});
  entry.owner.store(0);
}

int Segment::claim_reader_entry(std::uint64_t token) {
  if (holds_reader_ >= 0) return -1;  // one entry per descriptor
  // Free entries first; then those whose owner is gone (their lock is free).
  for (int pass = 0; pass < 2; ++pass) {
    for (std::uint32_t r = 0; r < kMaxReaders; ++r) {
      ReaderEntry& entry = readers_->readers[r];
      if ((entry.owner.load() == 0) != (pass == 0)) continue;
      if (!try_lock_byte(fd_, reader_lock_byte(r))) continue;
      clean_reader_entry(r);  // nobody else holds it: whatever it says is a dead owner's
      entry.process.store(self_process());
      entry.owner.store(token);
      readers_->active.fetch_or(std::uint64_t{1} << r);
      holds_reader_ = static_cast<int>(r);
      return static_cast<int>(r);
    }
  }
  return -1;
}

void Segment::release_reader_entry(std::uint32_t r, std::uint64_t token) {
  ReaderEntry& entry = readers_->readers[r];
  // A forked child has a copy of our attachment and shares our descriptor (and its locks):
  // the entry stays its parent's.
  if (static_cast<int>(r) != holds_reader_ || entry.process.load().pid != self_process().pid ||
      entry.owner.load() != token)
    return;
  for (auto& word : entry.borrowed) word.store(0);
  readers_->sleeping.fetch_and(~(std::uint64_t{1} << r));
  readers_->active.fetch_and(~(std::uint64_t{1} << r));
  entry.process.store({});
  std::uint64_t expected = token;
  entry.owner.compare_exchange_strong(expected, 0);
  unlock_byte(fd_, reader_lock_byte(r));
  holds_reader_ = -1;
}

std::uint32_t Segment::reclaim_dead_readers() {
  std::uint32_t reclaimed = 0;
  for (std::uint32_t r = 0; r < kMaxReaders; ++r) {
    if (readers_->readers[r].owner.load() == 0 || !try_lock_reader(r)) continue;
    // The lock was free: its owner died. Cleaning under the lock; a cleaner that dies here
    // drops it, and the next one cleans again.
    clean_reader_entry(r);
    unlock_byte(fd_, reader_lock_byte(r));
    ++reclaimed;
  }
  return reclaimed;
}

std::uint32_t Segment::reader_count() const {
  std::uint32_t count = 0;
  for (const auto& entry : readers_->readers) count += entry.owner.load() != 0 ? 1 : 0;
  return count;
}

std::uint32_t Segment::dead_reader_count() const {
  std::uint32_t count = 0;
  for (std::uint32_t r = 0; r < kMaxReaders; ++r)
    if (readers_->readers[r].owner.load() != 0 && !reader_alive(r)) ++count;
  return count;
}

bool Segment::is_linked() const {
  struct stat mine {
  }, named{};
  if (::fstat(fd_, &mine) != 0 || ::stat(path_.c_str(), &named) != 0) return false;
  return mine.st_ino == named.st_ino && mine.st_dev == named.st_dev;
}

void Segment::retire() {
  // Retired first: a retirer that dies before the unlink leaves a file that the next
  // publisher recognises as a leftover.
  header_->retired.store(1);
  header_->wake_word.fetch_add(1);
  futex_wake_all(header_->wake_word);
  if (is_linked()) ::unlink(path_.c_str());
}

}  // namespace tidal::bus
