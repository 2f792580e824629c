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
#include <ctime>

#include "bus/error.hpp"
#include "bus/futex.hpp"
#include "bus/names.hpp"

namespace tidal::bus {
namespace {

constexpr std::uint64_t kPage = 4096;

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

std::uint64_t realtime_ns() {
  timespec now{};
  ::clock_gettime(CLOCK_REALTIME, &now);
  return static_cast<std::uint64_t>(now.tv_sec) * 1'000'000'000u +
         static_cast<std::uint64_t>(now.tv_nsec);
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
    : path_(std::move(path)), fd_(fd), header_(static_cast<SegmentHeader*>(base)), bytes_(bytes) {}

Segment::~Segment() {
  ::munmap(header_, bytes_);
  ::close(fd_);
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
  const std::uint64_t slots_offset =
      round_up(history_offset + spec.slot_count * sizeof(std::uint64_t), kPage);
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
  header->slots_offset = slots_offset;
  header->created_ns = realtime_ns();
  std::snprintf(header->type_name, sizeof header->type_name, "%s", spec.type_name.c_str());
  std::snprintf(header->topic, sizeof header->topic, "%s", spec.topic.c_str());
  header->publisher.store(self_owner());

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
  return std::shared_ptr<Segment>(new Segment(path, fd, base, bytes));
}

std::shared_ptr<Segment> Segment::open(const std::string& path, std::string& problem) {
  problem.clear();
  int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    if (errno != ENOENT) problem = fmt::format("cannot open {}: {}", path, std::strerror(errno));
    return nullptr;
  }
  struct stat st {};
  ::fstat(fd, &st);
  const auto size = static_cast<std::uint64_t>(st.st_size);
  auto bad = [&](const std::string& why) -> std::shared_ptr<Segment> {
    ::close(fd);
    problem =
        fmt::format("{} is not a Tidal segment ({}); `tidal doctor --clean` removes it", path, why);
    return nullptr;
  };
  if (size < sizeof(SegmentHeader)) return bad(fmt::format("truncated: only {} bytes", size));
  void* base = ::mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  if (base == MAP_FAILED) return bad(fmt::format("cannot map it: {}", std::strerror(errno)));
  const auto& h = *static_cast<const SegmentHeader*>(base);
  std::string why;
  if (h.magic != kSegmentMagic) {
    why = "no Tidal magic number";
  } else if (h.layout_version != kLayoutVersion) {
    why = fmt::format("layout version {}, this build reads {}", h.layout_version, kLayoutVersion);
  } else if (h.segment_bytes != size) {
    why = fmt::format("truncated: {} of {} bytes", size, h.segment_bytes);
  } else if (h.slot_count < 3 || h.slot_count > kMaxSlots ||
             h.history_offset < sizeof(SegmentHeader) ||
             h.slots_offset < h.history_offset + h.slot_count * 8 ||
             h.slot_stride < sizeof(SlotHeader) + h.message_bytes ||
             h.slots_offset + h.slot_stride * h.slot_count != size ||
             std::memchr(h.type_name, 0, sizeof h.type_name) == nullptr ||
             std::memchr(h.topic, 0, sizeof h.topic) == nullptr) {
    why = "inconsistent header";
  }
  if (!why.empty()) {
    ::munmap(base, size);
    return bad(why);
  }
  return std::shared_ptr<Segment>(new Segment(path, fd, base, size));
}

std::uint32_t Segment::reclaim_dead_readers() {
  std::uint32_t reclaimed = 0;
  for (std::uint32_t r = 0; r < kMaxReaders; ++r) {
    ReaderEntry& entry = header_->readers[r];
    Owner owner = entry.owner.load();
    if (owner == kNoOwner || owner == kReclaiming || is_alive(owner)) continue;
    // Only one reclaimer wins the entry; a new reader can claim it only after it is free.
    if (!entry.owner.compare_exchange_strong(owner, kReclaiming)) continue;
    for (auto& word : entry.borrowed) word.store(0);
    header_->sleeping_readers.fetch_and(~(std::uint64_t{1} << r));
    header_->active_readers.fetch_and(~(std::uint64_t{1} << r));
    entry.owner.store(kNoOwner);
    ++reclaimed;
  }
  return reclaimed;
}

std::uint32_t Segment::reader_count() const {
  std::uint32_t count = 0;
  for (const auto& entry : header_->readers) {
    Owner owner = entry.owner.load(std::memory_order_relaxed);
    if (owner != kNoOwner && owner != kReclaiming) ++count;
  }
  return count;
}

bool Segment::is_linked() const {
  struct stat mine {
  }, named{};
  if (::fstat(fd_, &mine) != 0 || ::stat(path_.c_str(), &named) != 0) return false;
  return mine.st_ino == named.st_ino && mine.st_dev == named.st_dev;
}

void Segment::retire() {
  if (is_linked()) ::unlink(path_.c_str());
  header_->retired.store(1);
  header_->wake_word.fetch_add(1);
  futex_wake_all(header_->wake_word);
}

}  // namespace tidal::bus
