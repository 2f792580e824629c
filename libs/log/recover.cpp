#include "log/recover.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <map>
#include <set>
#include <system_error>
#include <vector>

#include "log/error.hpp"
#include "log/file.hpp"
#include "log/records.hpp"
#include "log/stream.hpp"
#include "log/writer.hpp"

namespace tidal::log {

namespace {

using std::to_string;

// A record longer than this is taken for damage (as the readers refuse such chunks).
constexpr std::uint64_t kMaxRecordBytes = std::uint64_t{1} << 30;
constexpr std::size_t kScanBlockBytes = 1 << 20;

bool known_opcode(std::uint8_t opcode) {
  return (opcode >= 1 && opcode <= 0x0F) || opcode >= 0x80;  // 0x80 and up: private records
}

class Recovery {
 public:
  Recovery(const std::filesystem::path& input, std::filesystem::path output, RecoverOptions options)
      : input_(input), output_(std::move(output)), options_(options) {}
  RecoveryReport run();

 private:
  struct Framed {  // a record whose prefix fits the file
    std::uint8_t opcode;
    std::uint64_t length;  // of the content
  };
  void read_header();
  std::optional<Framed> frame(std::uint64_t offset) const;
  bool step();
  void lose(std::uint64_t offset, std::uint64_t bytes, const std::string& fault);
  void lose_times(std::uint64_t start_ns, std::uint64_t end_ns);
  // Moves position_ past a damaged record at `at`: to `end` where a record follows it, else
  // to the next sound chunk. Returns the bytes skipped.
  std::uint64_t skip_past(std::uint64_t at, std::uint64_t end);
  void resync(std::uint64_t from);
  // Opens the chunk in `content` and parses its records into `records_`; the fault if any.
  std::optional<std::string> open_chunk(std::span<const std::byte> content, Chunk& chunk);
  void lose_chunk(const Chunk* chunk, std::uint64_t offset, std::uint64_t bytes,
                  const std::string& fault);
  void keep_chunk(const Chunk& chunk);
  void keep(const Record& record);
  Writer& writer(std::string_view compression);

  InputFile input_;
  std::filesystem::path output_;
  RecoverOptions options_;
  Header header_;
  std::optional<Writer> writer_;
  Decompressor decompressor_;
  std::vector<std::byte> content_, storage_;
  std::vector<Record> records_;  // of the chunk being read, viewing content_ or storage_
  std::uint64_t position_ = 0;
  std::map<std::uint16_t, std::uint16_t> schema_ids_, channel_ids_;  // input id: output id
  std::set<std::uint16_t> lost_channels_;                            // their Schema was lost
  RecoveryReport report_;
};

RecoveryReport Recovery::run() {
  report_.input_bytes = input_.size();
  read_header();
  while (step()) {
  }
  Writer& out = writer("zstd");
  out.close();
  report_.output_bytes = out.bytes_written();
  return report_;
}

void Recovery::read_header() {
  const std::uint64_t size = input_.size();
  std::byte magic[sizeof kMagic];
  if (size == 0)
    throw Error(input_.path(), "empty file (0 bytes), not an MCAP log; nothing to recover");
  if (size < sizeof magic) throw Error(input_.path(), "not an MCAP file: too short for the magic");
  input_.read_at(0, magic);
  if (std::memcmp(magic, kMagic, sizeof magic) != 0)
    throw Error(input_.path(),
                "not an MCAP file: it does not start with the MCAP magic; nothing to recover");
  const std::optional<Framed> framed = frame(sizeof magic);
  if (!framed || framed->opcode != static_cast<std::uint8_t>(Opcode::Header))
    throw Error(input_.path(), "at byte 8: no whole Header record; nothing to recover");
  content_.resize(static_cast<std::size_t>(framed->length));
  input_.read_at(sizeof magic + kRecordPrefixBytes, content_);
  if (auto fault = parse(content_, header_))
    throw Error(input_.path(), "at byte 8: " + *fault + "; nothing to recover");
  position_ = sizeof magic + kRecordPrefixBytes + framed->length;
}

std::optional<Recovery::Framed> Recovery::frame(std::uint64_t offset) const {
  const std::uint64_t size = input_.size();
  if (offset > size || size - offset < kRecordPrefixBytes) return std::nullopt;
  std::byte bytes[kRecordPrefixBytes];
  input_.read_at(offset, bytes);
  const RecordPrefix prefix = parse_prefix(bytes);
  if (!known_opcode(prefix.opcode) || prefix.length > size - offset - kRecordPrefixBytes ||
      prefix.length > kMaxRecordBytes)
    return std::nullopt;
  return Framed{prefix.opcode, prefix.length};
}

Writer& Recovery::writer(std::string_view compression) {
  if (!writer_) {
    WriterOptions options;
    options.profile = header_.profile;
    options.library = header_.library;
    options.compression = options_.compression.value_or(
        compression_from_name(compression).value_or(Compression::Zstd));
    options.chunk_max_age = std::chrono::nanoseconds::max();  // chunks close where the input's did
    writer_.emplace(output_, std::move(options));
  }
  return *writer_;
}

void Recovery::lose(std::uint64_t offset, std::uint64_t bytes, const std::string& fault) {
  report_.lost_bytes += bytes;
  if (report_.first_fault.empty()) {
    report_.first_fault = fault;
    report_.first_fault_offset = offset;
  }
}

void Recovery::lose_times(std::uint64_t start_ns, std::uint64_t end_ns) {
  report_.lost_start_ns = std::min(report_.lost_start_ns.value_or(start_ns), start_ns);
  report_.lost_end_ns = std::max(report_.lost_end_ns.value_or(end_ns), end_ns);
}

// Reads the record at position_ and keeps it or counts it lost; false at the end.
bool Recovery::step() {
  const std::uint64_t size = input_.size();
  const std::uint64_t at = position_;
  if (at == size) return false;  // no Data End: the writer was stopped
  const std::optional<Framed> framed = frame(at);
  if (!framed) {
    std::byte prefix[kRecordPrefixBytes]{};  // as much of it as there is: the opcode at least
    input_.read_at(at, std::span(prefix).first(std::min<std::uint64_t>(size - at, sizeof prefix)));
    const bool cut = size - at < kRecordPrefixBytes ||
                     (known_opcode(parse_prefix(prefix).opcode) &&
                      parse_prefix(prefix).length > size - at - kRecordPrefixBytes);
    if (cut && parse_prefix(prefix).opcode == static_cast<std::uint8_t>(Opcode::Chunk)) {
      ++report_.lost_chunks;
      report_.lost_messages_uncounted = true;
      std::byte times[16];  // a cut chunk still says the times of its messages
      if (size - at >= kRecordPrefixBytes + sizeof times) {
        input_.read_at(at + kRecordPrefixBytes, times);
        std::uint64_t start = 0, end = 0;
        std::memcpy(&start, times, 8);
        std::memcpy(&end, times + 8, 8);
        if (start <= end && end != 0) lose_times(start, end);
      }
    }
    const RecordPrefix read = parse_prefix(prefix);
    const std::string fault = !cut ? "a record that makes no sense (opcode " +
                                         to_string(read.opcode) + ", length " +
                                         to_string(read.length) + ")"
                              : size - at < kRecordPrefixBytes
                                  ? "the file ends inside a record's opcode and length"
                                  : "a " + opcode_name(read.opcode) + " record of " +
                                        to_string(read.length) + " bytes, but the file has " +
                                        to_string(size - at - kRecordPrefixBytes) + " left (cut)";
    resync(at + 1);
    lose(at, position_ - at, fault);
    return position_ < size;
  }
  const std::uint64_t end = at + kRecordPrefixBytes + framed->length;
  content_.resize(static_cast<std::size_t>(framed->length));
  input_.read_at(at + kRecordPrefixBytes, content_);
  const auto opcode = static_cast<Opcode>(framed->opcode);
  if (opcode == Opcode::DataEnd) {
    report_.data_section_complete = true;
    return false;
  }
  if (opcode == Opcode::Footer) return false;
  position_ = end;
  if (opcode == Opcode::Chunk) {
    Chunk chunk;
    const bool framed_chunk = !parse(content_, chunk);
    if (auto fault = open_chunk(content_, chunk)) {
      lose_chunk(framed_chunk ? &chunk : nullptr, at, skip_past(at, end), *fault);
      return true;
    }
    keep_chunk(chunk);
    return true;
  }
  Record record;
  std::optional<std::string> fault;
  if (!parse_record(framed->opcode, content_, record, fault)) return true;  // private: skipped
  if (fault) {
    if (opcode == Opcode::Message) ++report_.lost_messages;
    lose(at, skip_past(at, end), *fault);
    return true;
  }
  switch (opcode) {
    case Opcode::Schema:
    case Opcode::Channel:
    case Opcode::Message:
    case Opcode::Attachment:
    case Opcode::Metadata:
      keep(record);
      break;
    default:  // indexes, statistics: rebuilt; a second Header: of no use
      break;
  }
  return true;
}

std::uint64_t Recovery::skip_past(std::uint64_t at, std::uint64_t end) {
  if (frame(end) || end == input_.size()) {
    position_ = end;
  } else {
    resync(at + 1);  // the length may be what is damaged
  }
  return position_ - at;
}

std::optional<std::string> Recovery::open_chunk(std::span<const std::byte> content, Chunk& chunk) {
  records_.clear();
  if (auto fault = parse(content, chunk)) return fault;
  std::span<const std::byte> inner;
  if (auto fault =
          open_chunk_records(chunk, options_.max_chunk_bytes, decompressor_, storage_, inner))
    return fault;
  for (std::size_t position = 0; position < inner.size();) {
    ChunkRecord piece;
    if (auto fault = next_chunk_record(inner, position, piece)) return fault;
    Record record;
    std::optional<std::string> fault;
    if (!parse_record(piece.opcode, piece.content, record, fault)) continue;  // private: skipped
    if (fault) return "in the Chunk, at record byte " + to_string(piece.offset) + ": " + *fault;
    records_.push_back(std::move(record));
  }
  return std::nullopt;
}

void Recovery::lose_chunk(const Chunk* chunk, std::uint64_t offset, std::uint64_t bytes,
                          const std::string& fault) {
  ++report_.lost_chunks;
  lose(offset, bytes, fault);
  report_.lost_messages_uncounted = true;  // its records cannot be trusted to count them
  if (chunk && chunk->message_end_time_ns != 0 &&
      chunk->message_start_time_ns <= chunk->message_end_time_ns)
    lose_times(chunk->message_start_time_ns, chunk->message_end_time_ns);
}

void Recovery::keep_chunk(const Chunk& chunk) {
  Writer& out = writer(chunk.compression);
  out.close_chunk();  // what came before it, outside chunks
  for (const Record& record : records_) keep(record);
  out.close_chunk();
  ++report_.kept_chunks;
}

void Recovery::keep(const Record& record) {
  Writer& out = writer("zstd");
  if (const auto* schema = std::get_if<Schema>(&record)) {
    if (schema->id != 0 && !schema_ids_.contains(schema->id))
      schema_ids_[schema->id] = out.add_schema(schema->name, schema->encoding, schema->data);
  } else if (const auto* channel = std::get_if<Channel>(&record)) {
    if (channel_ids_.contains(channel->id) || lost_channels_.contains(channel->id)) return;
    const auto schema = schema_ids_.find(channel->schema_id);
    if (channel->schema_id != 0 && schema == schema_ids_.end()) {
      lost_channels_.insert(channel->id);  // its Schema was in a lost record
      return;
    }
    channel_ids_[channel->id] =
        out.add_channel(channel->topic, channel->schema_id == 0 ? 0 : schema->second,
                        channel->message_encoding, channel->metadata);
  } else if (const auto* message = std::get_if<Message>(&record)) {
    const auto channel = channel_ids_.find(message->channel_id);
    if (channel == channel_ids_.end()) {  // its Channel was in a lost record
      ++report_.lost_messages;
      lose_times(message->log_time_ns, message->log_time_ns);
      return;
    }
    Message copy = *message;
    copy.channel_id = channel->second;
    out.write(copy);
    ++report_.kept_messages;
  } else if (const auto* attachment = std::get_if<Attachment>(&record)) {
    out.attach(*attachment);
    ++report_.kept_attachments;
  } else if (const auto* metadata = std::get_if<Metadata>(&record)) {
    out.write_metadata(*metadata);
    ++report_.kept_metadata;
  }
}

// Moves position_ to the next chunk at or after `from` that opens and matches its CRC, or to
// the end of the file.
void Recovery::resync(std::uint64_t from) {
  const std::uint64_t size = input_.size();
  std::vector<std::byte> block;
  for (std::uint64_t base = from; base < size; base += kScanBlockBytes) {
    block.resize(static_cast<std::size_t>(std::min<std::uint64_t>(kScanBlockBytes, size - base)));
    input_.read_at(base, block);
    for (std::size_t i = 0; i < block.size(); ++i) {
      if (block[i] != std::byte{static_cast<std::uint8_t>(Opcode::Chunk)}) continue;
      const std::optional<Framed> framed = frame(base + i);
      if (!framed) continue;
      std::vector<std::byte> content(static_cast<std::size_t>(framed->length));
      input_.read_at(base + i + kRecordPrefixBytes, content);
      Chunk chunk;
      // Only a CRC makes a chunk found among damaged bytes trustworthy.
      if (parse(content, chunk) || chunk.uncompressed_crc == 0 || open_chunk(content, chunk))
        continue;
      position_ = base + i;
      return;
    }
  }
  position_ = size;
}

}  // namespace

RecoveryReport recover(const std::filesystem::path& input, const std::filesystem::path& output,
                       RecoverOptions options) {
  std::error_code error;
  if (std::filesystem::equivalent(input, output, error))
    throw Error(output, "is the file being recovered; give another output file");
  // Written beside the output and renamed at the end: a failed recovery leaves no half file.
  std::filesystem::path partial = output;
  partial += ".partial-" + to_string(::getpid());
  try {
    RecoveryReport report = Recovery(input, partial, options).run();
    std::filesystem::rename(partial, output, error);
    if (error)
      throw Error(output, "cannot rename " + partial.string() + " to it: " + error.message());
    return report;
  } catch (...) {
    std::filesystem::remove(partial, error);
    throw;
  }
}

}  // namespace tidal::log
