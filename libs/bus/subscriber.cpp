#include "bus/subscriber.hpp"

#include <fmt/format.h>
#include <immintrin.h>
#include <poll.h>
#include <pthread.h>
#include <sys/inotify.h>
#include <sys/random.h>
#include <unistd.h>
#include <cerrno>
#include <cstring>
#include <thread>
#include <utility>

#include "base/clock.hpp"
#include "bus/error.hpp"
#include "bus/futex.hpp"
#include "bus/names.hpp"

namespace tidal::bus {

namespace {

// A token per attachment, unique across processes and namespaces in practice (random per
// process, counted within it), so that an entry is only ever released by the one holding it.
std::uint64_t new_attachment_token() {
  static std::atomic<std::uint64_t> counter{0};
  static const std::uint64_t process_bits = [] {
    std::uint64_t bits = 0;
    if (::getrandom(&bits, sizeof bits, 0) != sizeof bits) bits = realtime_ns() ^ ::getpid();
    return bits;
  }();
  const std::uint64_t token = process_bits ^ (++counter * 0x9e3779b97f4a7c15ull);
  return token != 0 ? token : 1;
}

// Bumped in every forked child: attachments made before the fork are the parent's, whose
// entries and borrows a child's copies must not touch (no getpid() on the sample path).
std::atomic<std::uint32_t> fork_generation{0};

std::uint32_t current_fork_generation() {
  static const bool registered = [] {
    ::pthread_atfork(nullptr, nullptr, [] { fork_generation.fetch_add(1); });
    return true;
  }();
  (void)registered;
  return fork_generation.load(std::memory_order_relaxed);
}

}  // namespace

// A subscriber's hold on one segment: its reader entry and which slots it borrows. Shared
// with the samples it handed out, so that a sample outlives a subscriber safely.
class Attachment {
 public:
  Attachment(std::shared_ptr<Segment> segment, std::uint32_t reader, std::uint64_t token)
      : segment(std::move(segment)),
        reader(reader),
        token(token),
        generation(current_fork_generation()),
        local(this->segment->header().slot_count, 0) {}
  ~Attachment() {
    if (ours()) segment->release_reader_entry(reader, token);
  }
  bool ours() const { return generation == fork_generation.load(std::memory_order_relaxed); }
  ReaderEntry& entry() { return segment->readers().readers[reader]; }
  std::uint64_t bit() const { return std::uint64_t{1} << reader; }
  void hold(std::uint32_t slot) {
    if (local[slot]++ == 0) entry().borrowed[slot / 64].fetch_or(std::uint64_t{1} << (slot % 64));
  }
  void release(std::uint32_t slot) {
    if (--local[slot] == 0 && ours())
      entry().borrowed[slot / 64].fetch_and(~(std::uint64_t{1} << (slot % 64)));
  }

  std::shared_ptr<Segment> segment;
  std::uint32_t reader;
  std::uint64_t token;
  std::uint32_t generation;
  std::vector<std::uint32_t> local;  // borrows per slot by this subscriber's samples
};

RawSample& RawSample::operator=(RawSample&& other) noexcept {
  if (this != &other) {
    if (attachment_) attachment_->release(slot_);
    attachment_ = std::move(other.attachment_);
    data_ = std::exchange(other.data_, nullptr);
    size_bytes_ = other.size_bytes_;
    seq_ = other.seq_;
    publish_ns_ = other.publish_ns_;
    missed_before_ = other.missed_before_;
    slot_ = other.slot_;
  }
  return *this;
}

RawSample::~RawSample() {
  if (attachment_) attachment_->release(slot_);
}

RawSubscriber::RawSubscriber(std::string topic, const msg::Descriptor* expected)
    : topic_(std::move(topic)), expected_(expected), constructed_ns_(realtime_ns()) {
  if (std::string problem = topic_error(topic_); !problem.empty())
    throw Error(fmt::format("cannot subscribe to '{}': {}", topic_, problem));
  topic_ = mapped_topic(topic_);  // TIDAL_REMAP, TIDAL_NAMESPACE
  if (std::string problem = topic_error(topic_); !problem.empty())
    throw Error(fmt::format("cannot subscribe to '{}' (TIDAL_NAMESPACE): {}", topic_, problem));
  path_ = segment_path(topic_);
  connect();
}

RawSubscriber::~RawSubscriber() {
  disconnect();
  if (inotify_fd_ >= 0) ::close(inotify_fd_);
}

std::string_view RawSubscriber::type_name() const {
  return attachment_ ? std::string_view(attachment_->segment->header().type_name) : "";
}
std::uint64_t RawSubscriber::schema_hash() const {
  return attachment_ ? attachment_->segment->header().schema_hash : 0;
}
std::size_t RawSubscriber::trailing_capacity() const {
  return attachment_ ? attachment_->segment->header().trailing_capacity : 0;
}

void RawSubscriber::disconnect() {
  attachment_.reset();
  status_ = SubscriberStatus::NoPublisher;
}

bool RawSubscriber::connect() {
  if (attachment_ && !attachment_->ours()) attachment_.reset();  // a forked child's copy
  if (attachment_) {
    if (attachment_->segment->header().retired.load(std::memory_order_relaxed) == 0) return true;
    disconnect();
  }
  // A topic we cannot read stays unreadable until its publisher replaces or removes it.
  if (rejected_ && rejected_->header().retired.load(std::memory_order_relaxed) == 0) return false;
  rejected_.reset();

  std::string problem;
  auto segment = Segment::open(path_, Access::Read, problem);
  if (!segment) {
    status_ = problem.empty() ? SubscriberStatus::NoPublisher : SubscriberStatus::Broken;
    error_ = problem;
    return false;
  }
  SegmentHeader& h = segment->header();
  if (h.retired.load() != 0) {
    status_ = SubscriberStatus::NoPublisher;
    return false;
  }
  if (expected_ != nullptr && h.schema_hash != expected_->schema_hash) {
    status_ = SubscriberStatus::SchemaMismatch;
    error_ = fmt::format(
        "topic {} carries {} (schema {:016x}), but this subscriber reads {} (schema {:016x}); "
        "subscribe with the publisher's type, or rebuild both from the same messages/",
        topic_, h.type_name, h.schema_hash, expected_->type_name, expected_->schema_hash);
    rejected_ = std::move(segment);
    return false;
  }
  const std::uint64_t token = new_attachment_token();
  const int r = segment->claim_reader_entry(token);  // takes a dead reader's entry if need be
  if (r < 0) {
    status_ = SubscriberStatus::Broken;
    error_ = fmt::format(
        "topic {} has {} live readers, the most a topic takes; `tidal topic info {}` "
        "lists them",
        topic_, kMaxReaders, topic_);
    rejected_ = std::move(segment);
    return false;
  }
  attachment_ =
      std::make_shared<Attachment>(std::move(segment), static_cast<std::uint32_t>(r), token);
  status_ = SubscriberStatus::Connected;
  error_.clear();
  if (inotify_fd_ >= 0) {  // not needed while connected; events would only pile up
    ::close(inotify_fd_);
    inotify_fd_ = -1;
  }
  // A subscriber older than the segment reads it from its first sample; a newer one starts at
  // the newest (latched).
  const std::uint64_t newest = seq_of(h.latest.load());
  last_seq_ = (constructed_ns_ < h.created_ns || newest == 0) ? 0 : newest - 1;
  pending_missed_ = 0;
  return true;
}

bool RawSubscriber::borrow(std::uint32_t slot, std::uint64_t seq, bool patient) {
  Attachment& a = *attachment_;
  a.hold(slot);
  auto& state = a.segment->slot(slot).seq;
  std::uint64_t now = state.load();
  if (now == kWriting && patient) {
    // The publisher may be about to give the slot back because it saw our borrow; that takes
    // it a few instructions. Still writing after that, it overwrites: the sample is gone.
    const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(50);
    while (now == kWriting && std::chrono::steady_clock::now() < until) {
      _mm_pause();
      now = state.load();
    }
  }
  if (now == seq) return true;
  a.release(slot);
  return false;
}

RawSample RawSubscriber::make_sample(std::uint32_t slot, std::uint64_t seq, std::uint64_t missed) {
  Segment& segment = *attachment_->segment;
  RawSample sample;
  sample.attachment_ = attachment_;
  sample.data_ = segment.payload(slot);
  sample.size_bytes_ = segment.slot(slot).payload_bytes;
  sample.publish_ns_ = segment.slot(slot).publish_ns;
  sample.seq_ = seq;
  sample.missed_before_ = missed;
  sample.slot_ = slot;
  last_seq_ = seq;
  return sample;
}

RawSample RawSubscriber::latest() {
  if (!connect()) return {};
  SegmentHeader& h = attachment_->segment->header();
  // Each retry means the publisher overwrote the slot between our two reads: rare.
  for (int attempt = 0; attempt < 64; ++attempt) {
    const std::uint64_t position = h.latest.load(std::memory_order_acquire);
    if (position == 0) return {};
    if (borrow(slot_of(position), seq_of(position), false)) {
      pending_missed_ = 0;  // skipping ahead on purpose is not missing
      return make_sample(slot_of(position), seq_of(position), 0);
    }
  }
  return {};
}

RawSample RawSubscriber::next() {
  // What a publisher published before it left is still read, in order, before moving on.
  if (attachment_ && attachment_->segment->header().retired.load(std::memory_order_relaxed)) {
    if (RawSample rest = next_in_segment()) return rest;
  }
  if (!connect()) return {};
  return next_in_segment();
}

RawSample RawSubscriber::next_in_segment() {
  Segment& segment = *attachment_->segment;
  SegmentHeader& h = segment.header();
  const std::uint64_t ring = h.slot_count;
  std::uint64_t newest = seq_of(h.latest.load(std::memory_order_acquire));
  while (last_seq_ < newest) {
    const std::uint64_t want = last_seq_ + 1;
    if (newest - want >= ring) {  // older than the history ring remembers
      const std::uint64_t oldest = newest - ring + 1;
      pending_missed_ += oldest - want;
      missed_ += oldest - want;
      last_seq_ = oldest - 1;
      continue;
    }
    const std::uint64_t position = segment.history(want).load(std::memory_order_acquire);
    if (seq_of(position) == want && borrow(slot_of(position), want, true)) {
      const std::uint64_t missed = std::exchange(pending_missed_, 0);
      return make_sample(slot_of(position), want, missed);
    }
    last_seq_ = want;
    ++pending_missed_;
    ++missed_;
    newest = seq_of(h.latest.load(std::memory_order_acquire));
  }
  return {};
}

// Readers that died keep their borrows until someone looks. The publisher only raises a flag
// when one is in its way; a waiting reader, whose path has system calls anyway, looks.
void RawSubscriber::reclaim_if_wanted() {
  Segment& segment = *attachment_->segment;
  if (segment.readers().reclaim_wanted.load(std::memory_order_relaxed) == 0) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_reclaim_ < std::chrono::seconds(1)) return;
  last_reclaim_ = now;
  segment.readers().reclaim_wanted.store(0, std::memory_order_relaxed);
  segment.reclaim_dead_readers();
}

WaitResult RawSubscriber::wait(std::chrono::nanoseconds timeout) {
  using Clock = std::chrono::steady_clock;
  const auto deadline = Clock::now() + timeout;
  while (true) {
    // What a publisher published before it left is still to be read (next() returns it).
    if (attachment_ && attachment_->segment->header().retired.load() != 0 &&
        seq_of(attachment_->segment->header().latest.load()) > last_seq_)
      return WaitResult::Ready;
    if (!connect()) {
      if (status_ == SubscriberStatus::SchemaMismatch || status_ == SubscriberStatus::Broken)
        return WaitResult::Error;
      if (!wait_for_topic(deadline)) return WaitResult::Timeout;
      continue;
    }
    reclaim_if_wanted();
    SegmentHeader& h = attachment_->segment->header();
    ReaderTable& table = attachment_->segment->readers();
    const std::uint32_t word = h.wake_word.load();
    if (seq_of(h.latest.load()) > last_seq_) return WaitResult::Ready;
    if (h.retired.load() != 0) continue;
    // Announce the sleep, then look once more: a publish in between either is seen here or
    // sees our bit and wakes us.
    const std::uint64_t bit = attachment_->bit();
    table.sleeping.fetch_or(bit);
    if (seq_of(h.latest.load()) <= last_seq_ && h.retired.load() == 0) {
      const auto left = deadline - Clock::now();
      if (left > Clock::duration::zero()) futex_wait(h.wake_word, word, left);
    }
    table.sleeping.fetch_and(~bit);
    if (seq_of(h.latest.load()) > last_seq_) return WaitResult::Ready;
    if (Clock::now() >= deadline) return WaitResult::Timeout;
  }
}

// Sleeps until a file appears in /dev/shm with the topic's name (inotify), or the deadline.
bool RawSubscriber::wait_for_topic(std::chrono::steady_clock::time_point deadline) {
  using Clock = std::chrono::steady_clock;
  if (inotify_fd_ < 0) {
    inotify_fd_ = ::inotify_init1(IN_CLOEXEC | IN_NONBLOCK);
    if (inotify_fd_ >= 0 && ::inotify_add_watch(inotify_fd_, std::string(kShmDir).c_str(),
                                                IN_CREATE | IN_MOVED_TO) < 0) {
      ::close(inotify_fd_);
      inotify_fd_ = -1;
    }
  }
  if (connect()) return true;  // it appeared before the watch was set
  const std::string_view name = std::string_view(path_).substr(kShmDir.size() + 1);
  while (true) {
    const auto left = std::chrono::ceil<std::chrono::milliseconds>(deadline - Clock::now());
    if (left.count() <= 0) return false;
    if (inotify_fd_ < 0) {  // no inotify here (limit reached): look every 10 ms instead
      std::this_thread::sleep_for(std::min(left, std::chrono::milliseconds(10)));
      return true;
    }
    pollfd ready{inotify_fd_, POLLIN, 0};
    if (::poll(&ready, 1, static_cast<int>(left.count())) <= 0) continue;
    alignas(inotify_event) char buffer[4096];
    const ssize_t n = ::read(inotify_fd_, buffer, sizeof buffer);
    for (ssize_t at = 0; at < n;) {
      const auto* event = reinterpret_cast<const inotify_event*>(buffer + at);
      if (event->len > 0 && name == event->name) return true;
      at += static_cast<ssize_t>(sizeof(inotify_event) + event->len);
    }
  }
}

}  // namespace tidal::bus
