#include "recording/recorder.hpp"

#include <fmt/format.h>
#include <fmt/std.h>
#include <fnmatch.h>
#include <sys/mman.h>
#include <xxhash.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <fstream>
#include <iterator>
#include <mutex>
#include <set>
#include <thread>

#include "base/clock.hpp"
#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/subscriber.hpp"
#include "log/error.hpp"
#include "log/writer.hpp"
#include "msg/cdr.hpp"
#include "msg/model_info.hpp"
#include "msg/motion_field.hpp"
#include "msg/motion_field_digest.hpp"

namespace tidal::recording {

using namespace std::chrono_literals;

std::filesystem::path split_file(const std::filesystem::path& file, std::size_t index) {
  std::filesystem::path split = file;
  split.replace_filename(
      fmt::format("{}_{}{}", file.stem().string(), index, file.extension().string()));
  return split;
}

bool matches_any(const std::vector<std::string>& patterns, const std::string& topic) {
  return std::any_of(patterns.begin(), patterns.end(), [&](const std::string& pattern) {
    return ::fnmatch(pattern.c_str(), topic.c_str(), 0) == 0;
  });
}

std::string field_mode_name(FieldMode mode, std::uint64_t every) {
  switch (mode) {
    case FieldMode::Digest:
      return "digest";
    case FieldMode::Every:
      return fmt::format("every {}", every);
    case FieldMode::All:
      return "all";
  }
  return "?";
}

namespace {

bool is_glob(const std::string& pattern) {
  return pattern.find_first_of("*?[") != std::string::npos;
}

// The CDR bytes of one sample. Large ones are mapped with huge pages where the kernel has
// them: a fresh 25 MB buffer of 4 KiB pages costs ~6000 page faults, 100-200 ms on the
// reference VM (memory the host hands out page by page), of 2 MiB pages ~2 ms.
class Bytes {
 public:
  explicit Bytes(std::size_t capacity) : capacity_(capacity) {
    if (capacity_ < log::Writer::kBorrowBytes) {
      data_ = new std::byte[capacity_];
      return;
    }
    void* mapped =
        ::mmap(nullptr, capacity_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (mapped == MAP_FAILED) throw std::bad_alloc();
    ::madvise(mapped, capacity_, MADV_HUGEPAGE);  // a hint: 4 KiB pages where it is refused
    data_ = static_cast<std::byte*>(mapped);
  }
  ~Bytes() {
    if (capacity_ < log::Writer::kBorrowBytes)
      delete[] data_;
    else
      ::munmap(data_, capacity_);
  }
  Bytes(const Bytes&) = delete;
  Bytes& operator=(const Bytes&) = delete;

  std::size_t capacity() const { return capacity_; }
  std::span<std::byte> room() { return {data_, capacity_}; }
  std::span<const std::byte> view() const { return {data_, size}; }
  std::size_t size = 0;  // of the bytes in use

 private:
  std::byte* data_ = nullptr;
  std::size_t capacity_;
};

// Large samples' buffers, reused once the log writer has them on disk, so that a recording
// of fields touches new memory only while its queue first fills. Thread-safe.
class BufferPool {
 public:
  explicit BufferPool(std::size_t keep_bytes) : keep_bytes_(keep_bytes) {}
  // `size` bytes to fill; a large buffer returns to the pool when its last owner lets go.
  std::shared_ptr<Bytes> take(std::size_t size) {
    std::unique_ptr<Bytes> bytes;
    if (size >= log::Writer::kBorrowBytes) {
      std::lock_guard lock(mutex_);
      auto best = free_.end();
      for (auto it = free_.begin(); it != free_.end(); ++it)
        if ((*it)->capacity() >= size &&
            (best == free_.end() || (*it)->capacity() < (*best)->capacity()))
          best = it;
      if (best != free_.end()) {
        bytes = std::move(*best);
        free_.erase(best);
        free_bytes_ -= bytes->capacity();
      }
    }
    if (!bytes) bytes = std::make_unique<Bytes>(size);
    bytes->size = size;
    if (size < log::Writer::kBorrowBytes) return std::shared_ptr<Bytes>(std::move(bytes));
    return {bytes.release(), [this](Bytes* spent) { give_back(std::unique_ptr<Bytes>(spent)); }};
  }

 private:
  void give_back(std::unique_ptr<Bytes> bytes) {
    std::lock_guard lock(mutex_);
    if (free_bytes_ + bytes->capacity() > keep_bytes_) return;  // unmapped here
    free_bytes_ += bytes->capacity();
    free_.push_back(std::move(bytes));
  }

  std::mutex mutex_;
  std::vector<std::unique_ptr<Bytes>> free_;
  std::size_t free_bytes_ = 0;
  const std::size_t keep_bytes_;
};

// One message for the writer thread, or (record == false) only news of a model hash.
struct Entry {
  std::string source{};   // the bus topic it came from (its missed counts)
  std::string channel{};  // the log's topic: source, or source + "/digest"
  const msg::Descriptor* type = nullptr;
  std::uint64_t seq = 0;
  std::uint64_t publish_ns = 0;
  std::uint64_t log_ns = 0;
  std::uint64_t missed_before = 0;            // on the first entry of a sample only
  std::shared_ptr<Bytes> cdr{};               // null with record == false
  std::optional<std::uint64_t> model_hash{};  // a ModelInfo sample's
  bool record = true;
};

// What an entry counts against RecorderOptions::queue_bytes.
std::size_t queue_cost(const Entry& entry) {
  return (entry.cdr ? entry.cdr->size : 0) + 256;
}

msg::MotionFieldDigest digest_of(const msg::MotionField& field) {
  msg::MotionFieldDigest digest;
  digest.header = field.header;
  digest.surrogate_seq = field.surrogate_seq;
  digest.model_hash = field.model_hash;
  digest.volume_ml = field.volume_ml;
  digest.flow_ml_s = field.flow_ml_s;
  digest.flags = field.flags;
  digest.size = field.size;
  digest.spacing_mm = field.spacing_mm;
  digest.origin_mm = field.origin_mm;
  digest.direction = field.direction;
  digest.displacement_count = field.displacement_mm.size();
  digest.displacement_xxh3 =
      XXH3_64bits(field.displacement_mm.data(), field.displacement_mm.size() * sizeof(float));
  return digest;
}

}  // namespace

struct Recorder::State {
  explicit State(RecorderOptions given) : options(std::move(given)), buffers(options.queue_bytes) {}

  RecorderOptions options;
  std::string launch_text;
  BufferPool buffers;  // before the queue and the writer, which hold its buffers

  // Readers: one thread per topic.
  struct Reader {
    std::string topic;
    bool record = true;       // false: only watched for its model hash
    bool found_late = false;  // found by discovery after the start: count what came before
    std::atomic<std::uint64_t> recorded{0}, missed{0};
    std::mutex mutex;  // guards type and problem
    std::string type, problem;
    std::thread thread;
  };
  std::vector<std::unique_ptr<Reader>> readers;
  std::set<std::string> known;  // topics with a reader
  bool first_discovery = true;
  std::atomic<bool> stopping{false};

  // The queue between the readers and the writer thread.
  std::mutex queue_mutex;
  std::condition_variable queue_filled, queue_drained;
  std::deque<Entry> queue;
  std::size_t queued_bytes = 0;
  bool writer_done = false;  // set by the writer once it stopped taking entries

  // The writer thread and what it alone touches.
  std::thread writer_thread;
  std::atomic<bool> writer_stop{false};
  std::unique_ptr<log::Writer> writer;
  std::size_t file_index = 0;
  std::uint64_t file_start_ns = 0;  // log time of the file's first message; 0: none yet
  std::map<std::pair<std::string, const msg::Descriptor*>, std::uint16_t> channels;
  // Missed counts per source topic, this file: of the messages in written chunks, and of
  // those in the open chunk; the newest tidal.missed record written and when.
  std::map<std::string, std::uint64_t> file_missed, open_chunk_missed, missed_on_file;
  std::map<std::string, std::uint64_t> model_hashes;  // per ModelInfo topic, newest
  mutable std::mutex files_mutex;
  std::vector<std::filesystem::path> files;
  std::set<std::string> recorded_topics;  // topics with a recording reader (writer reads it)
  std::optional<std::string> failure;
  bool stopped = false;

  bool selected(const std::string& topic) const {
    if (matches_any(options.exclude, topic)) return false;
    return options.all || matches_any(options.topics, topic);
  }
  bool splits() const { return options.split_bytes > 0 || options.split_duration.count() > 0; }

  void start_reader(const std::string& topic, bool record, bool found_late) {
    auto reader = std::make_unique<Reader>();
    reader->topic = topic;
    reader->record = record;
    reader->found_late = found_late;
    Reader* raw = reader.get();
    reader->thread = std::thread([this, raw] { read_topic(*raw); });
    readers.push_back(std::move(reader));
    known.insert(topic);
    if (record) {
      std::lock_guard lock(files_mutex);
      recorded_topics.insert(topic);
    }
  }

  void read_topic(Reader& reader);
  void entries_of(Reader& reader, const msg::Descriptor& type, const bus::RawSample& sample,
                  std::uint64_t& field_count, std::vector<Entry>& out);
  void push(std::vector<Entry>& entries);

  void write_loop();
  void open_file();
  void finish_file();
  void write_entry(Entry& entry);
  void chunk_written();
  std::map<std::string, std::uint64_t> missed_counts();
};

void Recorder::State::read_topic(Reader& reader) {
  bus::RawSubscriber subscriber{reader.topic};
  const msg::Descriptor* type = nullptr;
  std::uint64_t field_count = 0;
  bool first = true;
  std::vector<Entry> entries;
  // After stop, what is there is still read, then the thread ends.
  while (true) {
    bus::RawSample sample = subscriber.next();
    if (!sample) {
      if (stopping.load()) return;
      if (subscriber.wait(50ms) == bus::WaitResult::Error) {
        std::lock_guard lock(reader.mutex);
        reader.problem = subscriber.error();
        if (stopping.load()) return;
        std::this_thread::sleep_for(100ms);
      }
      continue;
    }
    if (type == nullptr || type->schema_hash != subscriber.schema_hash()) {
      type = msg::find_descriptor(subscriber.type_name());
      std::lock_guard lock(reader.mutex);
      reader.type = std::string(subscriber.type_name());
      if (type == nullptr || type->schema_hash != subscriber.schema_hash()) {
        reader.problem = fmt::format("carries {} (schema {:016x}), which this build does not know",
                                     subscriber.type_name(), subscriber.schema_hash());
        type = nullptr;
        continue;
      }
      reader.type = std::string(type->name);
    }
    std::uint64_t missed = sample.missed_before();
    if (first && reader.found_late) missed += sample.seq() - 1;  // published before we found it
    first = false;
    entries.clear();
    entries_of(reader, *type, sample, field_count, entries);
    if (!entries.empty()) entries.front().missed_before = missed;
    if (reader.record) {
      reader.recorded += 1;
      reader.missed += missed;
    }
    push(entries);
  }
}

void Recorder::State::entries_of(Reader& reader, const msg::Descriptor& type,
                                 const bus::RawSample& sample, std::uint64_t& field_count,
                                 std::vector<Entry>& out) {
  const auto make = [&](std::string channel, const msg::Descriptor& as, const void* message) {
    Entry entry{.source = reader.topic,
                .channel = std::move(channel),
                .type = &as,
                .seq = sample.seq(),
                .publish_ns = sample.publish_ns(),
                .log_ns = realtime_ns()};
    entry.cdr = buffers.take(msg::cdr_size(as, message));
    msg::encode_cdr(as, message, entry.cdr->room());
    out.push_back(std::move(entry));
  };
  if (type.schema_hash == msg::ModelInfo::descriptor().schema_hash) {
    const auto& info = *reinterpret_cast<const msg::ModelInfo*>(sample.data());
    if (reader.record)
      make(reader.topic, type, sample.data());
    else
      out.push_back({.source = reader.topic, .record = false});
    out.back().model_hash = info.model_hash;
    return;
  }
  if (!reader.record) return;
  if (type.schema_hash != msg::MotionField::descriptor().schema_hash) {
    make(reader.topic, type, sample.data());
    return;
  }
  const auto& field = *reinterpret_cast<const msg::MotionField*>(sample.data());
  const bool whole = options.fields == FieldMode::All ||
                     (options.fields == FieldMode::Every && field_count % options.field_every == 0);
  ++field_count;
  if (whole) make(reader.topic, type, sample.data());
  if (options.fields != FieldMode::All) {
    const msg::MotionFieldDigest digest = digest_of(field);
    make(reader.topic + "/digest", msg::MotionFieldDigest::descriptor(), &digest);
  }
}

void Recorder::State::push(std::vector<Entry>& entries) {
  std::size_t bytes = 0;
  for (const Entry& entry : entries) bytes += queue_cost(entry);
  // Small samples may use a reserve beyond the limit, so that whole fields filling the queue
  // make the field reader fall behind, not the 1 kHz topics beside it (the reserve holds
  // minutes of small samples).
  constexpr std::size_t kSmall = 64 << 10, kReserve = 64 << 20;
  const std::size_t limit = options.queue_bytes + (bytes <= kSmall ? kReserve : 0);
  std::unique_lock lock(queue_mutex);
  // Waiting here makes this reader fall behind the bus, which then counts what it misses.
  queue_drained.wait(lock, [&] { return writer_done || queued_bytes < limit; });
  if (writer_done) return;
  for (Entry& entry : entries) queue.push_back(std::move(entry));
  queued_bytes += bytes;
  queue_filled.notify_one();
}

void Recorder::State::open_file() {
  const std::filesystem::path path = splits() ? split_file(options.file, file_index) : options.file;
  if (std::filesystem::exists(path))
    throw RecorderError(fmt::format("{} exists: remove it or give another -o", path));
  log::WriterOptions writer_options;
  writer_options.compression = options.compression;
  writer_options.chunk_max_age = options.chunk_max_age;
  writer_options.sync_on_close = true;  // a file the recorder says it wrote is on the disk
  writer = std::make_unique<log::Writer>(path, writer_options);
  {
    std::lock_guard lock(files_mutex);
    files.push_back(path);
  }
  channels.clear();
  file_missed.clear();
  open_chunk_missed.clear();
  missed_on_file.clear();
  file_start_ns = 0;
  log::Metadata about{.name = "tidal.recording", .metadata = options.about};
  about.metadata["fields"] = field_mode_name(options.fields, options.field_every);
  about.metadata["domain"] = bus::domain();
  about.metadata["file_index"] = std::to_string(file_index);
  writer->write_metadata(about);
  if (options.launch_file) {
    const auto now = realtime_ns();
    const auto* bytes = reinterpret_cast<const std::byte*>(launch_text.data());
    writer->attach({.log_time_ns = now,
                    .create_time_ns = now,
                    .name = options.launch_file->filename().string(),
                    .media_type = "application/toml",
                    .data = {bytes, bytes + launch_text.size()}});
  }
  if (!model_hashes.empty()) {
    log::Metadata model{.name = "tidal.model", .metadata = {}};
    for (const auto& [topic, hash] : model_hashes)
      model.metadata[topic] = fmt::format("{:016x}", hash);
    writer->write_metadata(model);
  }
}

// The open chunk is on disk now: its messages' missed counts count as written, and when they
// changed a tidal.missed record after it says so. A recorder killed with SIGKILL thus leaves
// the counts of every chunk it wrote (the last record holds them all; readers take the newest
// value of each topic). Records come at most as often as chunks, and only when counts change.
void Recorder::State::chunk_written() {
  for (const auto& [topic, count] : open_chunk_missed) file_missed[topic] += count;
  open_chunk_missed.clear();
  std::map<std::string, std::uint64_t> counts = missed_counts();
  if (counts == missed_on_file) return;
  log::Metadata missed{.name = "tidal.missed", .metadata = {}};
  for (const auto& [topic, count] : counts) missed.metadata[topic] = std::to_string(count);
  writer->write_metadata(missed);
  missed_on_file = std::move(counts);
}

// Every recorded topic's count of this file (0 for none), of the messages in written chunks.
std::map<std::string, std::uint64_t> Recorder::State::missed_counts() {
  std::map<std::string, std::uint64_t> counts;
  {
    std::lock_guard lock(files_mutex);
    for (const std::string& topic : recorded_topics) counts[topic] = 0;
  }
  for (const auto& [topic, count] : file_missed) counts[topic] = count;
  return counts;
}

void Recorder::State::finish_file() {
  if (!writer) return;
  writer->close_chunk();
  chunk_written();
  if (missed_on_file.empty()) {  // nothing was ever missed: the file still says so
    log::Metadata missed{.name = "tidal.missed", .metadata = {}};
    for (const auto& [topic, count] : missed_counts())
      missed.metadata[topic] = std::to_string(count);
    writer->write_metadata(missed);
  }
  writer->close();
  writer.reset();
}

void Recorder::State::write_entry(Entry& entry) {
  if (entry.model_hash && model_hashes[entry.source] != *entry.model_hash) {
    model_hashes[entry.source] = *entry.model_hash;
    writer->write_metadata(
        {.name = "tidal.model",
         .metadata = {{entry.source, fmt::format("{:016x}", *entry.model_hash)}}});
  }
  if (!entry.record) return;
  if (splits() && file_start_ns != 0 &&
      ((options.split_bytes > 0 && writer->bytes_written() >= options.split_bytes) ||
       (options.split_duration.count() > 0 && entry.log_ns > file_start_ns &&
        entry.log_ns - file_start_ns >= std::uint64_t(options.split_duration.count())))) {
    finish_file();
    ++file_index;
    open_file();
  }
  if (file_start_ns == 0) file_start_ns = entry.log_ns;
  open_chunk_missed[entry.source] += entry.missed_before;
  auto [channel, added] = channels.try_emplace({entry.channel, entry.type}, 0);
  if (added) channel->second = writer->add_channel(entry.channel, *entry.type);
  const std::uint64_t chunks = writer->statistics().chunk_count;
  const std::span<const std::byte> cdr = entry.cdr->view();
  writer->write({.channel_id = channel->second,
                 .sequence = static_cast<std::uint32_t>(entry.seq),
                 .log_time_ns = entry.log_ns,
                 .publish_time_ns = entry.publish_ns,
                 .data = cdr},
                std::move(entry.cdr));  // a large one is written from its buffer, not copied
  if (writer->statistics().chunk_count != chunks) chunk_written();  // this message's chunk too
}

void Recorder::State::write_loop() {
  std::deque<Entry> batch;
  try {
    while (true) {
      {
        std::unique_lock lock(queue_mutex);
        // Awake at least every 50 ms, to write a chunk that has been open too long.
        queue_filled.wait_for(lock, 50ms, [&] { return !queue.empty() || writer_stop.load(); });
        if (queue.empty() && writer_stop.load()) break;
        batch.swap(queue);
      }
      // Entries count against the queue's limit until written (their buffers are in use till
      // then); readers waiting for room are told every MiB.
      std::size_t written = 0;
      for (Entry& entry : batch) {
        written += queue_cost(entry);
        write_entry(entry);
        if (written >= (1u << 20) || &entry == &batch.back()) {
          std::lock_guard lock(queue_mutex);
          queued_bytes -= written;
          written = 0;
          queue_drained.notify_all();
        }
      }
      batch.clear();
      if (writer->close_chunk_if_due()) chunk_written();
    }
    finish_file();
  } catch (const std::exception& error) {
    std::lock_guard lock(files_mutex);
    failure = error.what();
  }
  std::lock_guard lock(queue_mutex);
  writer_done = true;
  queue_drained.notify_all();
}

Recorder::Recorder(RecorderOptions options) : state_(std::make_unique<State>(std::move(options))) {
  State& s = *state_;
  if (!s.options.all && s.options.topics.empty())
    throw RecorderError("no topics to record: name some, or give --all");
  for (const std::string& topic : s.options.topics)
    if (!is_glob(topic))
      if (std::string problem = bus::topic_error(topic); !problem.empty())
        throw RecorderError(fmt::format("'{}' is not a topic name or glob: {}", topic, problem));
  if (s.options.fields == FieldMode::Every && s.options.field_every == 0)
    throw RecorderError("--fields every N needs N of 1 or more");
  if (s.options.launch_file) {
    std::ifstream in(*s.options.launch_file, std::ios::binary);
    if (!in || std::filesystem::is_directory(*s.options.launch_file))
      throw RecorderError(fmt::format("cannot read the launch file {}", *s.options.launch_file));
    s.launch_text.assign(std::istreambuf_iterator<char>(in), {});
  }
  s.open_file();
  s.writer_thread = std::thread([&s] { s.write_loop(); });
  for (const std::string& topic : s.options.topics)
    if (!is_glob(topic) && !matches_any(s.options.exclude, topic))
      s.start_reader(topic, true, false);  // older than the topic: reads it from its first sample
}

Recorder::~Recorder() {
  try {
    stop();
  } catch (const std::exception&) {  // nobody is left to tell
  }
}

std::vector<std::string> Recorder::discover() {
  State& s = *state_;
  std::vector<std::string> started;
  if (s.stopped) return started;
  for (const bus::TopicInfo& info : bus::list_topics(bus::domain())) {
    if (!info.problem.empty() || info.retired || s.known.contains(info.topic)) continue;
    const bool record = s.selected(info.topic);
    if (!record && info.type_name != msg::ModelInfo::descriptor().type_name) continue;
    s.start_reader(info.topic, record, !s.first_discovery);
    if (record) started.push_back(info.topic);
  }
  s.first_discovery = false;
  return started;
}

std::vector<TopicCount> Recorder::stop() {
  State& s = *state_;
  std::vector<TopicCount> counts;
  if (!s.stopped) {
    s.stopped = true;
    s.stopping = true;
    for (auto& reader : s.readers) reader->thread.join();
    s.writer_stop = true;
    s.queue_filled.notify_one();
    s.writer_thread.join();
  }
  for (const auto& reader : s.readers) {
    if (!reader->record) continue;
    std::lock_guard lock(reader->mutex);
    counts.push_back(
        {reader->topic, reader->type, reader->recorded, reader->missed, reader->problem});
  }
  std::sort(counts.begin(), counts.end(),
            [](const TopicCount& a, const TopicCount& b) { return a.topic < b.topic; });
  if (s.failure) throw log::Error(s.options.file, *s.failure);
  return counts;
}

std::vector<std::filesystem::path> Recorder::files() const {
  std::lock_guard lock(state_->files_mutex);
  return state_->files;
}

std::optional<std::string> Recorder::failure() const {
  std::lock_guard lock(state_->files_mutex);
  return state_->failure;
}

}  // namespace tidal::recording
