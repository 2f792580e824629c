#include "log/writer.hpp"

#include <algorithm>
#include <cstring>
#include <limits>
#include <utility>

#include "log/error.hpp"

namespace tidal::log {

std::string tidal_library() {
  return "tidal " TIDAL_VERSION;
}

Writer::Writer(std::filesystem::path file, WriterOptions options)
    : options_(std::move(options)),
      out_(std::move(file)),
      compressor_(options_.compression, options_.zstd_level) {
  scratch_.assign(std::begin(kMagic), std::end(kMagic));
  append_record(scratch_, Header{options_.profile, options_.library}, options_.record_padding);
  write_data(scratch_);
}

Writer::~Writer() {
  if (closed_ || failed_) return;
  try {
    close();
  } catch (...) {  // a destructor has nobody to tell: close() is how callers learn of it
  }
}

void Writer::check_open(const char* call) const {
  if (failed_)
    throw Error(file(), std::string(call) + ": an earlier write failed, the log is incomplete");
  if (closed_) throw Error(file(), std::string(call) + " after close()");
}

void Writer::write_data(std::span<const std::byte> first, std::span<const std::byte> second) {
  const std::span<const std::byte> parts[2] = {first, second};
  write_parts(parts, crc32(second, crc32(first, data_crc_)));
}

void Writer::write_parts(std::span<const std::span<const std::byte>> parts,
                         std::uint32_t crc_after) {
  try {
    out_.write(parts);
  } catch (const Error&) {
    failed_ = true;
    throw;
  }
  data_crc_ = crc_after;
}

std::uint16_t Writer::add_schema(std::string_view name, std::string_view encoding,
                                 std::span<const std::byte> data) {
  check_open("add_schema");
  for (const Schema& schema : schemas_) {
    if (schema.name == name && schema.encoding == encoding && std::ranges::equal(schema.data, data))
      return schema.id;
  }
  if (schemas_.size() >= std::numeric_limits<std::uint16_t>::max())
    throw Error(file(), "add_schema: a log holds at most 65535 schemas");
  Schema schema{static_cast<std::uint16_t>(schemas_.size() + 1), std::string(name),
                std::string(encoding), std::vector<std::byte>(data.begin(), data.end())};
  if (options_.chunked) {
    append_to_chunk(schema);
  } else {
    scratch_.clear();
    append_record(scratch_, schema, options_.record_padding);
    write_data(scratch_);
  }
  schemas_.push_back(std::move(schema));
  statistics_.schema_count = static_cast<std::uint16_t>(schemas_.size());
  return schemas_.back().id;
}

std::uint16_t Writer::add_schema(const msg::Descriptor& type) {
  return add_schema(type.type_name, "ros2msg",
                    std::as_bytes(std::span(type.schema_text.data(), type.schema_text.size())));
}

std::uint16_t Writer::add_channel(std::string_view topic, std::uint16_t schema_id,
                                  std::string_view message_encoding, StringMap metadata) {
  check_open("add_channel");
  if (schema_id > schemas_.size())
    throw Error(file(), "add_channel " + std::string(topic) + ": no schema has id " +
                            std::to_string(schema_id));
  if (channels_.size() >= std::numeric_limits<std::uint16_t>::max())
    throw Error(file(), "add_channel: a log holds at most 65535 channels");
  Channel channel{static_cast<std::uint16_t>(channels_.size() + 1), schema_id, std::string(topic),
                  std::string(message_encoding), std::move(metadata)};
  if (options_.chunked) {
    append_to_chunk(channel);
    // Every channel of a chunk gets a message index, even one that has no message in it yet.
    if (options_.message_indexes) {
      chunk_index_of_channel_.emplace(channel.id, chunk_message_indexes_.size());
      chunk_message_indexes_.push_back({channel.id, {}});
    }
  } else {
    scratch_.clear();
    append_record(scratch_, channel, options_.record_padding);
    write_data(scratch_);
  }
  channel_by_id_.emplace(channel.id, channels_.size());
  channels_.push_back(std::move(channel));
  statistics_.channel_count = static_cast<std::uint32_t>(channels_.size());
  return channels_.back().id;
}

std::uint16_t Writer::add_channel(std::string_view topic, const msg::Descriptor& type) {
  // The ros2 profile requires the key; Tidal's topics have no DDS QoS to offer.
  return add_channel(topic, add_schema(type), "cdr", {{"offered_qos_profiles", ""}});
}

template <typename Record>
void Writer::append_to_chunk(const Record& record) {
  const std::size_t start = chunk_.size();
  append_record(chunk_, record);
  count_chunk_bytes(std::span(chunk_).subspan(start));
}

void Writer::count_chunk_bytes(std::span<const std::byte> bytes) {
  if (chunk_size_ == 0) chunk_opened_at_ = options_.now();
  chunk_crc_ = crc32(bytes, chunk_crc_);
  chunk_size_ += bytes.size();
}

void Writer::write(const Message& message) {
  write(message, nullptr);
}

void Writer::write(const Message& message, std::shared_ptr<const void> owner) {
  check_open("write");
  if (!channel_by_id_.contains(message.channel_id))
    throw Error(file(), "write: no channel has id " + std::to_string(message.channel_id));
  statistics_.count_message(message.channel_id, message.log_time_ns);
  if (!options_.chunked) {
    scratch_.clear();
    append_record(scratch_, message);
    write_data(scratch_);
    return;
  }
  add_to_chunk(message, std::move(owner));
  if (chunk_size_ >= options_.chunk_bytes) {
    write_chunk();
  } else {
    close_chunk_if_due();
  }
}

void Writer::add_to_chunk(const Message& message, std::shared_ptr<const void> owner) {
  const std::uint64_t offset = chunk_size_;
  if (owner && options_.compression == Compression::None && message.data.size() >= kBorrowBytes) {
    const std::size_t start = chunk_.size();
    append_message_prefix(chunk_, message);
    count_chunk_bytes(std::span(chunk_).subspan(start));
    chunk_borrowed_.push_back({chunk_.size(), message.data, std::move(owner)});
    count_chunk_bytes(message.data);
  } else {
    append_to_chunk(message);
  }
  if (options_.message_indexes) {
    auto [slot, added] =
        chunk_index_of_channel_.emplace(message.channel_id, chunk_message_indexes_.size());
    if (added) chunk_message_indexes_.push_back({message.channel_id, {}});
    chunk_message_indexes_[slot->second].records.push_back({message.log_time_ns, offset});
  }
  if (chunk_message_count_ == 0) {
    chunk_start_ns_ = chunk_end_ns_ = message.log_time_ns;
  } else {
    chunk_start_ns_ = std::min(chunk_start_ns_, message.log_time_ns);
    chunk_end_ns_ = std::max(chunk_end_ns_, message.log_time_ns);
  }
  ++chunk_message_count_;
}

void Writer::attach(const Attachment& attachment) {
  check_open("attach");
  const std::uint64_t offset = out_.position();
  scratch_.clear();
  const std::size_t length = append_record(scratch_, attachment, options_.record_padding);
  write_data(scratch_);
  if (options_.attachment_indexes) {
    attachment_indexes_.push_back({offset, length, attachment.log_time_ns,
                                   attachment.create_time_ns, attachment.data.size(),
                                   attachment.name, attachment.media_type});
  }
  ++statistics_.attachment_count;
}

void Writer::write_metadata(const Metadata& metadata) {
  check_open("write_metadata");
  const std::uint64_t offset = out_.position();
  scratch_.clear();
  const std::size_t length = append_record(scratch_, metadata, options_.record_padding);
  write_data(scratch_);
  if (options_.metadata_indexes) metadata_indexes_.push_back({offset, length, metadata.name});
  ++statistics_.metadata_count;
}

void Writer::close_chunk() {
  check_open("close_chunk");
  write_chunk();
}

bool Writer::close_chunk_if_due() {
  check_open("close_chunk_if_due");
  if (chunk_size_ == 0 || options_.now() - chunk_opened_at_ < options_.chunk_max_age) return false;
  write_chunk();
  return true;
}

void Writer::write_chunk() {
  if (chunk_size_ == 0) return;
  Chunk chunk;
  chunk.message_start_time_ns = chunk_start_ns_;
  chunk.message_end_time_ns = chunk_end_ns_;
  chunk.uncompressed_size = chunk_size_;
  chunk.uncompressed_crc = chunk_crc_;
  chunk.compression = compression_name(options_.compression);
  const std::uint64_t chunk_start = out_.position();
  std::uint64_t records_size = 0;
  scratch_.clear();
  if (options_.compression == Compression::None) {
    // The records as they are, gathered from chunk_ and the borrowed data: no copy, no CRC
    // pass (the data section's CRC follows from the chunk's).
    append_chunk_prefix(scratch_, chunk, chunk_size_);
    std::vector<std::span<const std::byte>> parts{scratch_};
    std::size_t copied = 0;
    for (const Borrowed& borrowed : chunk_borrowed_) {
      parts.push_back(std::span(chunk_).subspan(copied, borrowed.after - copied));
      parts.push_back(borrowed.data);
      copied = borrowed.after;
    }
    parts.push_back(std::span(chunk_).subspan(copied));
    write_parts(parts, crc32_combine(crc32(scratch_, data_crc_), chunk_crc_, chunk_size_));
    records_size = chunk_size_;
  } else {
    const std::span<const std::byte> records = compressor_.compress(chunk_);
    append_chunk_prefix(scratch_, chunk, records.size());
    write_data(scratch_, records);
    records_size = records.size();
  }
  const std::uint64_t chunk_length = scratch_.size() + records_size;

  ChunkIndex index{chunk_start_ns_,   chunk_end_ns_, chunk_start, chunk_length, {}, 0,
                   chunk.compression, records_size,  chunk_size_};
  scratch_.clear();
  for (const MessageIndex& message_index : chunk_message_indexes_) {
    index.message_index_offsets[message_index.channel_id] = out_.position() + scratch_.size();
    append_record(scratch_, message_index, options_.record_padding);
  }
  index.message_index_length = scratch_.size();
  write_data(scratch_);
  if (options_.chunk_indexes) chunk_indexes_.push_back(std::move(index));
  ++statistics_.chunk_count;

  chunk_.clear();
  chunk_borrowed_.clear();  // their owners may reuse the data now
  chunk_size_ = 0;
  chunk_crc_ = 0;
  chunk_message_count_ = 0;
  chunk_start_ns_ = chunk_end_ns_ = 0;
  chunk_message_indexes_.clear();
  chunk_index_of_channel_.clear();
}

void Writer::close() {
  if (closed_) return;
  check_open("close");
  write_chunk();
  scratch_.clear();
  append_record(scratch_, DataEnd{data_crc_});
  write_data(scratch_);
  write_summary_and_footer();
  try {
    if (options_.sync_on_close) out_.sync();
    out_.close();
  } catch (const Error&) {
    failed_ = true;
    throw;
  }
  closed_ = true;
}

void Writer::write_summary_and_footer() {
  const std::uint64_t summary_start = out_.position();
  const std::span<const std::byte> padding = options_.record_padding;
  std::vector<SummaryOffset> groups;
  scratch_.clear();
  // Summary records grouped by opcode, each group found through its Summary Offset.
  auto group = [&](Opcode opcode, auto&& append_records) {
    const std::size_t start = scratch_.size();
    append_records();
    if (scratch_.size() > start)
      groups.push_back(
          {static_cast<std::uint8_t>(opcode), summary_start + start, scratch_.size() - start});
  };
  group(Opcode::Schema, [&] {
    if (options_.repeated_schemas)
      for (const Schema& schema : schemas_) append_record(scratch_, schema, padding);
  });
  group(Opcode::Channel, [&] {
    if (options_.repeated_channels)
      for (const Channel& channel : channels_) append_record(scratch_, channel, padding);
  });
  group(Opcode::Statistics, [&] {
    if (options_.statistics) append_record(scratch_, statistics_, padding);
  });
  group(Opcode::MetadataIndex, [&] {
    for (const MetadataIndex& index : metadata_indexes_) append_record(scratch_, index, padding);
  });
  group(Opcode::AttachmentIndex, [&] {
    for (const AttachmentIndex& index : attachment_indexes_)
      append_record(scratch_, index, padding);
  });
  group(Opcode::ChunkIndex, [&] {
    for (const ChunkIndex& index : chunk_indexes_) append_record(scratch_, index, padding);
  });

  Footer footer;
  footer.summary_start = scratch_.empty() ? 0 : summary_start;
  if (options_.summary_offsets && !groups.empty()) {
    footer.summary_offset_start = summary_start + scratch_.size();
    for (const SummaryOffset& offset : groups) append_record(scratch_, offset, padding);
  }
  // The summary CRC covers the summary and the footer up to the CRC itself.
  append_record(scratch_, footer);
  const std::size_t crc_at = scratch_.size() - sizeof footer.summary_crc;
  footer.summary_crc = crc32(std::span(scratch_).first(crc_at));
  std::memcpy(scratch_.data() + crc_at, &footer.summary_crc, sizeof footer.summary_crc);
  scratch_.insert(scratch_.end(), std::begin(kMagic), std::end(kMagic));
  try {
    out_.write(scratch_);
  } catch (const Error&) {
    failed_ = true;
    throw;
  }
}

}  // namespace tidal::log
