#include "log/reader.hpp"

#include <algorithm>
#include <cstring>
#include <set>
#include <string>
#include <tuple>

#include "log/error.hpp"
#include "log/stream.hpp"

namespace tidal::log {

namespace {

constexpr std::size_t kTailBytes = kFooterRecordBytes + sizeof kMagic;

bool is_magic(std::span<const std::byte> bytes) {
  return bytes.size() == sizeof kMagic && std::memcmp(bytes.data(), kMagic, sizeof kMagic) == 0;
}

}  // namespace

Reader::Reader(std::filesystem::path file, ReaderOptions options)
    : options_(options), input_(std::move(file)) {
  read_header();
  if (read_footer_and_summary() && summary_is_enough()) {
    used_summary_ = true;
    for (const ChunkIndex& chunk : chunks_) {
      if (chunk.message_index_offsets.empty()) {
        chunk_channels_.emplace_back();  // not indexed: the chunk must be read to know
        continue;
      }
      std::vector<std::uint16_t> channels;
      for (const auto& [channel, offset] : chunk.message_index_offsets) channels.push_back(channel);
      chunk_channels_.emplace_back(std::move(channels));
    }
  } else {
    scan();
  }
}

void Reader::fail(std::uint64_t offset, const std::string& fault) const {
  throw Error(input_.path(), "at byte " + std::to_string(offset) + ": " + fault);
}

void Reader::read_header() {
  const std::uint64_t size = input_.size();
  if (size == 0) fail(0, "empty file (0 bytes), not an MCAP log");
  std::byte magic[sizeof kMagic];
  if (size < sizeof magic) fail(0, "not an MCAP file: too short for the MCAP magic");
  input_.read_at(0, magic);
  if (!is_magic(magic)) fail(0, "not an MCAP file: it does not start with the MCAP magic");
  if (size < sizeof magic + kRecordPrefixBytes)
    fail(sizeof magic, "truncated: the file ends inside the Header");
  std::byte prefix_bytes[kRecordPrefixBytes];
  input_.read_at(sizeof magic, prefix_bytes);
  const RecordPrefix prefix = parse_prefix(prefix_bytes);
  if (prefix.opcode != static_cast<std::uint8_t>(Opcode::Header))
    fail(sizeof magic, "the first record is a " + opcode_name(prefix.opcode) + ", not a Header");
  const std::uint64_t content_at = sizeof magic + kRecordPrefixBytes;
  if (prefix.length > size - content_at)
    fail(sizeof magic, "truncated: the Header claims " + std::to_string(prefix.length) +
                           " bytes, the file has " + std::to_string(size - content_at) + " left");
  std::vector<std::byte> content(static_cast<std::size_t>(prefix.length));
  input_.read_at(content_at, content);
  if (auto fault = parse(content, header_)) fail(sizeof magic, *fault);
  data_start_ = content_at + prefix.length;
}

bool Reader::read_footer_and_summary() {
  const std::uint64_t size = input_.size();
  if (size < data_start_ + kTailBytes)
    fail(size,
         "truncated: the file ends without a Footer and the closing magic (was the "
         "writer stopped before it closed the log?)");
  std::byte tail[kTailBytes];
  const std::uint64_t footer_at = size - kTailBytes;
  input_.read_at(footer_at, tail);
  const auto tail_bytes = std::span<const std::byte>(tail);
  if (!is_magic(tail_bytes.last(sizeof kMagic)))
    fail(size - sizeof kMagic,
         "truncated or unfinished: the file does not end with the MCAP "
         "magic (was the writer stopped before it closed the log?)");
  const RecordPrefix prefix = parse_prefix(tail_bytes.first<kRecordPrefixBytes>());
  if (prefix.opcode != static_cast<std::uint8_t>(Opcode::Footer) ||
      prefix.length != kFooterContentBytes)
    fail(footer_at, "no Footer record before the closing magic");
  if (auto fault = parse(tail_bytes.subspan(kRecordPrefixBytes, kFooterContentBytes), footer_))
    fail(footer_at, *fault);
  if (footer_.summary_start == 0) return false;
  if (footer_.summary_start < data_start_ || footer_.summary_start > footer_at)
    fail(footer_at, "the Footer's summary_start " + std::to_string(footer_.summary_start) +
                        " is outside the file's records (" + std::to_string(data_start_) + " to " +
                        std::to_string(footer_at) + ")");
  if (footer_.summary_offset_start != 0 && (footer_.summary_offset_start < footer_.summary_start ||
                                            footer_.summary_offset_start > footer_at))
    fail(footer_at, "the Footer's summary_offset_start " +
                        std::to_string(footer_.summary_offset_start) + " is outside the summary");
  std::vector<std::byte> summary(static_cast<std::size_t>(footer_at - footer_.summary_start));
  input_.read_at(footer_.summary_start, summary);
  if (footer_.summary_crc != 0) {
    // The CRC covers the summary and the Footer up to the CRC itself.
    const std::uint32_t crc = crc32(tail_bytes.first(kFooterRecordBytes - 4), crc32(summary));
    if (crc != footer_.summary_crc)
      fail(footer_.summary_start, "summary CRC mismatch: the Footer says " +
                                      std::to_string(footer_.summary_crc) + ", the bytes give " +
                                      std::to_string(crc));
  }
  read_summary(summary, footer_.summary_start);
  return true;
}

void Reader::read_summary(std::span<const std::byte> summary, std::uint64_t summary_start) {
  std::size_t position = 0;
  Record record;
  while (position < summary.size()) {
    const std::uint64_t offset = summary_start + position;
    const std::size_t left = summary.size() - position;
    if (left < kRecordPrefixBytes) fail(offset, "a partial record at the end of the summary");
    const RecordPrefix prefix = parse_prefix(summary.subspan(position).first<kRecordPrefixBytes>());
    if (prefix.length > left - kRecordPrefixBytes)
      fail(offset, "a " + opcode_name(prefix.opcode) + " record of " +
                       std::to_string(prefix.length) + " bytes runs past the summary");
    const auto content =
        summary.subspan(position + kRecordPrefixBytes, static_cast<std::size_t>(prefix.length));
    position += kRecordPrefixBytes + static_cast<std::size_t>(prefix.length);
    std::optional<std::string> fault;
    if (!parse_record(prefix.opcode, content, record, fault)) continue;  // unknown: skip
    if (fault) fail(offset, *fault);
    if (auto* schema = std::get_if<Schema>(&record)) {
      if (schema->id != 0) schemas_.emplace(schema->id, std::move(*schema));
    } else if (auto* channel = std::get_if<Channel>(&record)) {
      channels_.emplace(channel->id, std::move(*channel));
    } else if (auto* chunk = std::get_if<ChunkIndex>(&record)) {
      chunks_.push_back(std::move(*chunk));
    } else if (auto* attachment = std::get_if<AttachmentIndex>(&record)) {
      attachments_.push_back(std::move(*attachment));
    } else if (auto* metadata = std::get_if<MetadataIndex>(&record)) {
      metadata_.push_back(std::move(*metadata));
    } else if (auto* statistics = std::get_if<Statistics>(&record)) {
      statistics_ = std::move(*statistics);
    } else if (!std::holds_alternative<SummaryOffset>(record)) {
      fail(offset, "a " + opcode_name(prefix.opcode) +
                       " record in the summary section, where it does not belong");
    }
  }
}

bool Reader::summary_is_enough() const {
  const Statistics* counts = statistics_ ? &*statistics_ : nullptr;
  // What the summary does not list, and the statistics do not say is absent, needs a scan.
  if (chunks_.empty() && (!counts || counts->message_count > 0)) return false;
  if (counts && counts->chunk_count != chunks_.size()) return false;
  if (attachments_.empty() && (!counts || counts->attachment_count > 0)) return false;
  if (metadata_.empty() && (!counts || counts->metadata_count > 0)) return false;
  if (counts &&
      (counts->channel_count > channels_.size() || counts->schema_count > schemas_.size()))
    return false;
  if (!chunks_.empty() && channels_.empty()) return false;
  for (const auto& [id, channel] : channels_) {
    if (channel.schema_id != 0 && !schemas_.contains(channel.schema_id)) return false;
  }
  return true;
}

void Reader::scan() {
  RecordStream stream(input_.path(),
                      {.open_chunks = true, .max_chunk_bytes = options_.max_chunk_bytes});
  chunks_.clear();
  chunk_channels_.clear();
  attachments_.clear();
  metadata_.clear();
  std::optional<Statistics> from_file;
  Statistics counted;
  std::set<std::uint16_t> chunk_channels;
  bool data_ended = false;
  auto finish_chunk = [&] {
    if (!chunk_channels_.empty() && !chunk_channels_.back())
      chunk_channels_.back().emplace(chunk_channels.begin(), chunk_channels.end());
  };
  while (const Record* record = stream.next()) {
    const std::uint64_t offset = stream.record_offset();
    if (const auto* schema = std::get_if<Schema>(record)) {
      if (schema->id != 0) schemas_.emplace(schema->id, *schema);
    } else if (const auto* channel = std::get_if<Channel>(record)) {
      channels_.emplace(channel->id, *channel);
    } else if (const auto* message = std::get_if<Message>(record)) {
      if (!channels_.contains(message->channel_id))
        fail(offset, "a Message on channel " + std::to_string(message->channel_id) +
                         " before any Channel record defines it");
      counted.count_message(message->channel_id, message->log_time_ns);
      if (stream.offset_in_chunk()) {
        chunk_channels.insert(message->channel_id);
      } else {
        loose_messages_.push_back(
            {offset, stream.record_length(), message->log_time_ns, message->channel_id});
      }
    } else if (const auto* chunk = std::get_if<Chunk>(record)) {
      finish_chunk();
      chunk_channels.clear();
      chunks_.push_back({chunk->message_start_time_ns,
                         chunk->message_end_time_ns,
                         offset,
                         stream.record_length(),
                         {},
                         0,
                         chunk->compression,
                         chunk->records.size(),
                         chunk->uncompressed_size});
      chunk_channels_.emplace_back();
      ++counted.chunk_count;
    } else if (const auto* index = std::get_if<MessageIndex>(record)) {
      if (!chunks_.empty() && !data_ended) {
        chunks_.back().message_index_offsets[index->channel_id] = offset;
        chunks_.back().message_index_length += stream.record_length();
      }
    } else if (const auto* attachment = std::get_if<Attachment>(record)) {
      attachments_.push_back({offset, stream.record_length(), attachment->log_time_ns,
                              attachment->create_time_ns, attachment->data.size(), attachment->name,
                              attachment->media_type});
      ++counted.attachment_count;
    } else if (const auto* metadata = std::get_if<Metadata>(record)) {
      metadata_.push_back({offset, stream.record_length(), metadata->name});
      ++counted.metadata_count;
    } else if (std::holds_alternative<DataEnd>(*record)) {
      data_ended = true;
    } else if (const auto* statistics = std::get_if<Statistics>(record)) {
      from_file = *statistics;
    }
  }
  finish_chunk();
  counted.schema_count = static_cast<std::uint16_t>(schemas_.size());
  counted.channel_count = static_cast<std::uint32_t>(channels_.size());
  statistics_ = from_file ? from_file : counted;
}

void Reader::read_record(std::uint64_t offset, std::uint64_t length, Opcode opcode,
                         std::vector<std::byte>& out) const {
  const std::string what = opcode_name(static_cast<std::uint8_t>(opcode));
  if (length < kRecordPrefixBytes || offset > input_.size() || length > input_.size() - offset)
    fail(offset, "an index points at a " + what + " record of " + std::to_string(length) +
                     " bytes, which the file (" + std::to_string(input_.size()) +
                     " bytes) cannot hold");
  std::byte prefix_bytes[kRecordPrefixBytes];
  input_.read_at(offset, prefix_bytes);
  const RecordPrefix prefix = parse_prefix(prefix_bytes);
  if (prefix.opcode != static_cast<std::uint8_t>(opcode) ||
      prefix.length != length - kRecordPrefixBytes)
    fail(offset, "an index points at a " + what + " record of " + std::to_string(length) +
                     " bytes, but there is a " + opcode_name(prefix.opcode) + " record of " +
                     std::to_string(kRecordPrefixBytes + prefix.length) + " bytes");
  out.resize(static_cast<std::size_t>(prefix.length));
  input_.read_at(offset + kRecordPrefixBytes, out);
}

Attachment Reader::read_attachment(const AttachmentIndex& index) const {
  std::vector<std::byte> content;
  read_record(index.offset, index.length, Opcode::Attachment, content);
  Attachment attachment;
  if (auto fault = parse(content, attachment)) fail(index.offset, *fault);
  if (!attachment_crc_matches(content, attachment))
    fail(index.offset, "attachment CRC mismatch in \"" + attachment.name + "\"");
  return attachment;
}

Metadata Reader::read_metadata(const MetadataIndex& index) const {
  std::vector<std::byte> content;
  read_record(index.offset, index.length, Opcode::Metadata, content);
  Metadata metadata;
  if (auto fault = parse(content, metadata)) fail(index.offset, *fault);
  return metadata;
}

std::vector<MessageIndex> Reader::read_message_indexes(const ChunkIndex& chunk) const {
  std::vector<MessageIndex> indexes;
  std::vector<std::byte> content;
  for (const auto& [channel, offset] : chunk.message_index_offsets) {
    if (offset > input_.size() || input_.size() - offset < kRecordPrefixBytes)
      fail(offset, "a Message Index offset past the end of the file");
    std::byte prefix_bytes[kRecordPrefixBytes];
    input_.read_at(offset, prefix_bytes);
    const RecordPrefix prefix = parse_prefix(prefix_bytes);
    if (prefix.length > input_.size() - offset - kRecordPrefixBytes)
      fail(offset, "a Message Index record runs past the end of the file");
    read_record(offset, kRecordPrefixBytes + prefix.length, Opcode::MessageIndex, content);
    MessageIndex& index = indexes.emplace_back();
    if (auto fault = parse(content, index)) fail(offset, *fault);
    if (index.channel_id != channel)
      fail(offset, "the chunk index lists this Message Index for channel " +
                       std::to_string(channel) + ", but it is for channel " +
                       std::to_string(index.channel_id));
  }
  return indexes;
}

MessageCursor Reader::messages(MessageFilter filter) const {
  return MessageCursor(*this, std::move(filter));
}

// ---- MessageCursor

bool MessageCursor::Pending::operator>(const Pending& other) const {
  return std::tie(log_time_ns, file_offset, chunk_offset) >
         std::tie(other.log_time_ns, other.file_offset, other.chunk_offset);
}

MessageCursor::MessageCursor(const Reader& reader, MessageFilter filter)
    : reader_(&reader), filter_(std::move(filter)) {
  if (!filter_.topics.empty()) {
    wanted_channels_.assign(std::size_t{1} << 16, false);
    for (const auto& [id, channel] : reader.channels_) {
      if (std::ranges::find(filter_.topics, channel.topic) != filter_.topics.end())
        wanted_channels_[id] = true;
    }
  }
  for (std::size_t i = 0; i < reader.chunks_.size(); ++i) {
    const ChunkIndex& chunk = reader.chunks_[i];
    if (chunk.message_end_time_ns < filter_.start_time_ns ||
        chunk.message_start_time_ns > filter_.end_time_ns)
      continue;
    const auto& channels = reader.chunk_channels_[i];
    if (channels && std::ranges::none_of(*channels, [&](std::uint16_t id) { return wanted(id); }))
      continue;
    pending_.push({chunk.message_start_time_ns, chunk.chunk_start_offset, 0, i, true, {}, {}});
  }
  for (std::size_t i = 0; i < reader.loose_messages_.size(); ++i) {
    const Reader::LooseMessage& loose = reader.loose_messages_[i];
    if (loose.log_time_ns < filter_.start_time_ns || loose.log_time_ns > filter_.end_time_ns ||
        !wanted(loose.channel_id))
      continue;
    pending_.push({loose.log_time_ns, loose.offset, 0, i, false, {}, {}});
  }
}

bool MessageCursor::wanted(std::uint16_t channel_id) const {
  return wanted_channels_.empty() || wanted_channels_[channel_id];
}

std::optional<MessageView> MessageCursor::next() {
  while (!pending_.empty()) {
    Pending item = pending_.top();
    pending_.pop();
    if (item.is_chunk) {
      read_chunk(item.what);
      continue;
    }
    if (item.records) {
      current_ = std::move(item.records);
      return view(item.message);
    }
    const Reader::LooseMessage& loose = reader_->loose_messages_[item.what];
    reader_->read_record(loose.offset, loose.length, Opcode::Message, loose_);
    Message message;
    if (auto fault = parse(loose_, message)) reader_->fail(loose.offset, *fault);
    current_.reset();
    return view(message);
  }
  return std::nullopt;
}

void MessageCursor::read_chunk(std::size_t number) {
  const ChunkIndex& index = reader_->chunks_[number];
  auto raw = std::make_shared<std::vector<std::byte>>();
  reader_->read_record(index.chunk_start_offset, index.chunk_length, Opcode::Chunk, *raw);
  Chunk chunk;
  if (auto fault = parse(*raw, chunk)) reader_->fail(index.chunk_start_offset, *fault);
  if (chunk.message_start_time_ns != index.message_start_time_ns ||
      chunk.message_end_time_ns != index.message_end_time_ns ||
      chunk.compression != index.compression || chunk.records.size() != index.compressed_size ||
      chunk.uncompressed_size != index.uncompressed_size)
    reader_->fail(index.chunk_start_offset,
                  "the Chunk does not match its Chunk Index (times, compression or sizes)");
  auto decompressed = std::make_shared<std::vector<std::byte>>();
  std::span<const std::byte> records;
  if (auto fault = open_chunk_records(chunk, reader_->options_.max_chunk_bytes, decompressor_,
                                      *decompressed, records))
    reader_->fail(index.chunk_start_offset, *fault);
  std::shared_ptr<const std::vector<std::byte>> storage =
      chunk.compression.empty() ? std::move(raw) : std::move(decompressed);
  std::size_t position = 0;
  while (position < records.size()) {
    ChunkRecord inner;
    if (auto fault = next_chunk_record(records, position, inner))
      reader_->fail(index.chunk_start_offset, *fault);
    if (inner.opcode != static_cast<std::uint8_t>(Opcode::Message)) continue;
    Message message;
    if (auto fault = parse(inner.content, message))
      reader_->fail(index.chunk_start_offset,
                    "in the Chunk, at record byte " + std::to_string(inner.offset) + ": " + *fault);
    if (message.log_time_ns < filter_.start_time_ns || message.log_time_ns > filter_.end_time_ns ||
        !wanted(message.channel_id))
      continue;
    pending_.push({message.log_time_ns, index.chunk_start_offset, 1 + inner.offset, number, false,
                   storage, message});
  }
}

MessageView MessageCursor::view(const Message& message) const {
  const auto channel = reader_->channels_.find(message.channel_id);
  if (channel == reader_->channels_.end())
    throw Error(reader_->file(), "a message on channel " + std::to_string(message.channel_id) +
                                     ", which no Channel record defines");
  const Schema* schema = nullptr;
  if (channel->second.schema_id != 0) {
    const auto found = reader_->schemas_.find(channel->second.schema_id);
    if (found == reader_->schemas_.end())
      throw Error(reader_->file(), "channel " + std::to_string(message.channel_id) + " (" +
                                       channel->second.topic + ") names schema " +
                                       std::to_string(channel->second.schema_id) +
                                       ", which no Schema record defines");
    schema = &found->second;
  }
  return {&channel->second, schema, message};
}

}  // namespace tidal::log
