#include "log/records.hpp"

#include <isa-l/crc.h>
#include <zlib.h>

#include <bit>
#include <cstring>
#include <limits>

namespace tidal::log {

static_assert(std::endian::native == std::endian::little, "MCAP is little-endian; so is the host");

std::string opcode_name(std::uint8_t opcode) {
  static constexpr const char* kNames[] = {"",           "Header",           "Footer",
                                           "Schema",     "Channel",          "Message",
                                           "Chunk",      "Message Index",    "Chunk Index",
                                           "Attachment", "Attachment Index", "Statistics",
                                           "Metadata",   "Metadata Index",   "Summary Offset",
                                           "Data End"};
  if (opcode >= 1 && opcode <= 0x0F) return kNames[opcode];
  static constexpr char kHex[] = "0123456789abcdef";
  return std::string("unknown (0x") + kHex[opcode >> 4] + kHex[opcode & 15] + ")";
}

std::uint32_t crc32(std::span<const std::byte> bytes, std::uint32_t crc) {
  // ISA-L's reflected IEEE CRC is zlib's crc32, continued the same way.
  return ::crc32_gzip_refl(crc, reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size());
}

std::uint32_t crc32_combine(std::uint32_t crc_a, std::uint32_t crc_b, std::uint64_t length_b) {
  return static_cast<std::uint32_t>(::crc32_combine(crc_a, crc_b, static_cast<z_off_t>(length_b)));
}

namespace {

// ---- writing

template <typename T>
void put(std::vector<std::byte>& out, T value) {
  const std::size_t at = out.size();
  out.resize(at + sizeof value);
  std::memcpy(out.data() + at, &value, sizeof value);
}

void put_bytes(std::vector<std::byte>& out, std::span<const std::byte> bytes) {
  out.insert(out.end(), bytes.begin(), bytes.end());
}

void put_string(std::vector<std::byte>& out, std::string_view text) {
  put(out, static_cast<std::uint32_t>(text.size()));
  put_bytes(out, std::as_bytes(std::span(text.data(), text.size())));
}

void put_string_map(std::vector<std::byte>& out, const StringMap& map) {
  std::uint32_t bytes = 0;
  for (const auto& [key, value] : map) bytes += 8 + key.size() + value.size();
  put(out, bytes);
  for (const auto& [key, value] : map) {
    put_string(out, key);
    put_string(out, value);
  }
}

void put_id_map(std::vector<std::byte>& out, const std::map<std::uint16_t, std::uint64_t>& map) {
  put(out, static_cast<std::uint32_t>(map.size() * (2 + 8)));
  for (const auto& [key, value] : map) {
    put(out, key);
    put(out, value);
  }
}

// Writes the opcode and a length to patch; returns where the content starts.
std::size_t begin_record(std::vector<std::byte>& out, Opcode opcode) {
  put(out, static_cast<std::uint8_t>(opcode));
  put(out, std::uint64_t{0});
  return out.size();
}

std::size_t end_record(std::vector<std::byte>& out, std::size_t content_start,
                       std::span<const std::byte> padding = {}) {
  put_bytes(out, padding);
  const std::uint64_t length = out.size() - content_start;
  std::memcpy(out.data() + content_start - 8, &length, sizeof length);
  return kRecordPrefixBytes + length;
}

// ---- reading

// Reads fields in order; the first one that does not fit records the fault, and every later
// read fails too, so a parser checks once at the end.
class Fields {
 public:
  Fields(std::span<const std::byte> bytes, const char* record) : bytes_(bytes), record_(record) {}

  template <typename T>
  Fields& get(T& value, const char* field) {
    if (need(sizeof value, field)) {
      std::memcpy(&value, bytes_.data() + at_, sizeof value);
      at_ += sizeof value;
    }
    return *this;
  }
  Fields& string(std::string& value, const char* field) {
    std::uint32_t size = 0;
    if (get(size, field).need(size, field)) {
      value.assign(reinterpret_cast<const char*>(bytes_.data() + at_), size);
      at_ += size;
    }
    return *this;
  }
  // A u32 (or u64) byte length and that many bytes.
  template <typename Length>
  Fields& bytes(std::span<const std::byte>& value, const char* field) {
    Length size = 0;
    if (get(size, field).need(size, field)) {
      value = bytes_.subspan(at_, static_cast<std::size_t>(size));
      at_ += static_cast<std::size_t>(size);
    }
    return *this;
  }
  // The rest of the record.
  Fields& rest(std::span<const std::byte>& value) {
    if (!fault_) {
      value = bytes_.subspan(at_);
      at_ = bytes_.size();
    }
    return *this;
  }
  // A u32 byte length, then entries read by `entry` until that many bytes are used.
  template <typename Entry>
  Fields& entries(const char* field, Entry entry) {
    std::span<const std::byte> region;
    if (!bytes<std::uint32_t>(region, field)) return *this;
    Fields inner(region, record_);
    while (inner && inner.at_ < region.size()) entry(inner);
    if (!inner) fault_ = inner.fault_;
    return *this;
  }

  explicit operator bool() const { return !fault_; }
  std::optional<std::string> fault() const { return fault_; }
  std::size_t position() const { return at_; }

 private:
  bool need(std::uint64_t size, const char* field) {
    if (fault_) return false;
    if (size <= bytes_.size() - at_) return true;
    fault_ = std::string(record_) + ": " + field + " needs " + std::to_string(size) + " bytes, " +
             std::to_string(bytes_.size() - at_) + " are left";
    return false;
  }

  std::span<const std::byte> bytes_;
  const char* record_;
  std::size_t at_ = 0;
  std::optional<std::string> fault_;
};

void read_string_map(Fields& fields, StringMap& map, const char* field) {
  map.clear();
  fields.entries(field, [&](Fields& entry) {
    std::string key, value;
    if (entry.string(key, field).string(value, field)) map[std::move(key)] = std::move(value);
  });
}

void read_id_map(Fields& fields, std::map<std::uint16_t, std::uint64_t>& map, const char* field) {
  map.clear();
  fields.entries(field, [&](Fields& entry) {
    std::uint16_t key = 0;
    std::uint64_t value = 0;
    if (entry.get(key, field).get(value, field)) map[key] = value;
  });
}

std::size_t attachment_crc_bytes(const Attachment& record) {
  return 8 + 8 + 4 + record.name.size() + 4 + record.media_type.size() + 8 + record.data.size();
}

}  // namespace

// ---- append_record

std::size_t append_record(std::vector<std::byte>& out, const Header& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::Header);
  put_string(out, record.profile);
  put_string(out, record.library);
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const Footer& record) {
  const std::size_t start = begin_record(out, Opcode::Footer);
  put(out, record.summary_start);
  put(out, record.summary_offset_start);
  put(out, record.summary_crc);
  return end_record(out, start);
}

std::size_t append_record(std::vector<std::byte>& out, const Schema& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::Schema);
  put(out, record.id);
  put_string(out, record.name);
  put_string(out, record.encoding);
  put(out, static_cast<std::uint32_t>(record.data.size()));
  put_bytes(out, record.data);
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const Channel& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::Channel);
  put(out, record.id);
  put(out, record.schema_id);
  put_string(out, record.topic);
  put_string(out, record.message_encoding);
  put_string_map(out, record.metadata);
  return end_record(out, start, padding);
}

std::size_t append_message_prefix(std::vector<std::byte>& out, const Message& record) {
  const std::size_t start = out.size();
  put(out, static_cast<std::uint8_t>(Opcode::Message));
  put(out, std::uint64_t{2 + 4 + 8 + 8 + record.data.size()});
  put(out, record.channel_id);
  put(out, record.sequence);
  put(out, record.log_time_ns);
  put(out, record.publish_time_ns);
  return out.size() - start;
}

std::size_t append_record(std::vector<std::byte>& out, const Message& record) {
  const std::size_t prefix = append_message_prefix(out, record);
  put_bytes(out, record.data);
  return prefix + record.data.size();
}

void append_chunk_prefix(std::vector<std::byte>& out, const Chunk& record,
                         std::uint64_t records_size) {
  put(out, static_cast<std::uint8_t>(Opcode::Chunk));
  put(out, std::uint64_t{8 + 8 + 8 + 4 + 4 + record.compression.size() + 8 + records_size});
  put(out, record.message_start_time_ns);
  put(out, record.message_end_time_ns);
  put(out, record.uncompressed_size);
  put(out, record.uncompressed_crc);
  put_string(out, record.compression);
  put(out, records_size);
}

std::size_t append_record(std::vector<std::byte>& out, const Chunk& record) {
  const std::size_t start = out.size();
  append_chunk_prefix(out, record, record.records.size());
  put_bytes(out, record.records);
  return out.size() - start;
}

std::size_t append_record(std::vector<std::byte>& out, const MessageIndex& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::MessageIndex);
  put(out, record.channel_id);
  put(out, static_cast<std::uint32_t>(record.records.size() * 16));
  for (const MessageIndexEntry& entry : record.records) {
    put(out, entry.log_time_ns);
    put(out, entry.offset);
  }
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const ChunkIndex& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::ChunkIndex);
  put(out, record.message_start_time_ns);
  put(out, record.message_end_time_ns);
  put(out, record.chunk_start_offset);
  put(out, record.chunk_length);
  put_id_map(out, record.message_index_offsets);
  put(out, record.message_index_length);
  put_string(out, record.compression);
  put(out, record.compressed_size);
  put(out, record.uncompressed_size);
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const Attachment& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::Attachment);
  put(out, record.log_time_ns);
  put(out, record.create_time_ns);
  put_string(out, record.name);
  put_string(out, record.media_type);
  put(out, static_cast<std::uint64_t>(record.data.size()));
  put_bytes(out, record.data);
  put(out, crc32(std::span(out).subspan(start)));
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const AttachmentIndex& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::AttachmentIndex);
  put(out, record.offset);
  put(out, record.length);
  put(out, record.log_time_ns);
  put(out, record.create_time_ns);
  put(out, record.data_size);
  put_string(out, record.name);
  put_string(out, record.media_type);
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const Statistics& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::Statistics);
  put(out, record.message_count);
  put(out, record.schema_count);
  put(out, record.channel_count);
  put(out, record.attachment_count);
  put(out, record.metadata_count);
  put(out, record.chunk_count);
  put(out, record.message_start_time_ns);
  put(out, record.message_end_time_ns);
  put_id_map(out, record.channel_message_counts);
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const Metadata& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::Metadata);
  put_string(out, record.name);
  put_string_map(out, record.metadata);
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const MetadataIndex& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::MetadataIndex);
  put(out, record.offset);
  put(out, record.length);
  put_string(out, record.name);
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const SummaryOffset& record,
                          std::span<const std::byte> padding) {
  const std::size_t start = begin_record(out, Opcode::SummaryOffset);
  put(out, record.group_opcode);
  put(out, record.group_start);
  put(out, record.group_length);
  return end_record(out, start, padding);
}

std::size_t append_record(std::vector<std::byte>& out, const DataEnd& record) {
  const std::size_t start = begin_record(out, Opcode::DataEnd);
  put(out, record.data_section_crc);
  return end_record(out, start);
}

// ---- parse

std::optional<std::string> parse(std::span<const std::byte> content, Header& out) {
  Fields fields(content, "Header");
  fields.string(out.profile, "the profile").string(out.library, "the library");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, Footer& out) {
  Fields fields(content, "Footer");
  fields.get(out.summary_start, "summary_start")
      .get(out.summary_offset_start, "summary_offset_start")
      .get(out.summary_crc, "summary_crc");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, Schema& out) {
  Fields fields(content, "Schema");
  std::span<const std::byte> data;
  fields.get(out.id, "the id")
      .string(out.name, "the name")
      .string(out.encoding, "the encoding")
      .bytes<std::uint32_t>(data, "the data");
  if (fields) out.data.assign(data.begin(), data.end());
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, Channel& out) {
  Fields fields(content, "Channel");
  fields.get(out.id, "the id")
      .get(out.schema_id, "the schema id")
      .string(out.topic, "the topic")
      .string(out.message_encoding, "the message encoding");
  read_string_map(fields, out.metadata, "the metadata");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, Message& out) {
  Fields fields(content, "Message");
  fields.get(out.channel_id, "the channel id")
      .get(out.sequence, "the sequence")
      .get(out.log_time_ns, "log_time")
      .get(out.publish_time_ns, "publish_time")
      .rest(out.data);
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, Chunk& out) {
  Fields fields(content, "Chunk");
  fields.get(out.message_start_time_ns, "message_start_time")
      .get(out.message_end_time_ns, "message_end_time")
      .get(out.uncompressed_size, "uncompressed_size")
      .get(out.uncompressed_crc, "uncompressed_crc")
      .string(out.compression, "the compression")
      .bytes<std::uint64_t>(out.records, "the records field");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, MessageIndex& out) {
  Fields fields(content, "Message Index");
  fields.get(out.channel_id, "the channel id");
  out.records.clear();
  fields.entries("the records field", [&](Fields& entry) {
    MessageIndexEntry item;
    if (entry.get(item.log_time_ns, "a log time").get(item.offset, "an offset"))
      out.records.push_back(item);
  });
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, ChunkIndex& out) {
  Fields fields(content, "Chunk Index");
  fields.get(out.message_start_time_ns, "message_start_time")
      .get(out.message_end_time_ns, "message_end_time")
      .get(out.chunk_start_offset, "chunk_start_offset")
      .get(out.chunk_length, "chunk_length");
  read_id_map(fields, out.message_index_offsets, "message_index_offsets");
  fields.get(out.message_index_length, "message_index_length")
      .string(out.compression, "the compression")
      .get(out.compressed_size, "compressed_size")
      .get(out.uncompressed_size, "uncompressed_size");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, Attachment& out) {
  Fields fields(content, "Attachment");
  std::span<const std::byte> data;
  fields.get(out.log_time_ns, "log_time")
      .get(out.create_time_ns, "create_time")
      .string(out.name, "the name")
      .string(out.media_type, "the media type")
      .bytes<std::uint64_t>(data, "the data")
      .get(out.crc, "the CRC");
  if (fields) out.data.assign(data.begin(), data.end());
  return fields.fault();
}

bool attachment_crc_matches(std::span<const std::byte> content, const Attachment& parsed) {
  const std::size_t covered = attachment_crc_bytes(parsed);
  return parsed.crc == 0 ||
         (covered <= content.size() && crc32(content.first(covered)) == parsed.crc);
}

std::optional<std::string> parse(std::span<const std::byte> content, AttachmentIndex& out) {
  Fields fields(content, "Attachment Index");
  fields.get(out.offset, "the offset")
      .get(out.length, "the length")
      .get(out.log_time_ns, "log_time")
      .get(out.create_time_ns, "create_time")
      .get(out.data_size, "data_size")
      .string(out.name, "the name")
      .string(out.media_type, "the media type");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, Statistics& out) {
  Fields fields(content, "Statistics");
  fields.get(out.message_count, "message_count")
      .get(out.schema_count, "schema_count")
      .get(out.channel_count, "channel_count")
      .get(out.attachment_count, "attachment_count")
      .get(out.metadata_count, "metadata_count")
      .get(out.chunk_count, "chunk_count")
      .get(out.message_start_time_ns, "message_start_time")
      .get(out.message_end_time_ns, "message_end_time");
  read_id_map(fields, out.channel_message_counts, "channel_message_counts");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, Metadata& out) {
  Fields fields(content, "Metadata");
  fields.string(out.name, "the name");
  read_string_map(fields, out.metadata, "the metadata");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, MetadataIndex& out) {
  Fields fields(content, "Metadata Index");
  fields.get(out.offset, "the offset").get(out.length, "the length").string(out.name, "the name");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, SummaryOffset& out) {
  Fields fields(content, "Summary Offset");
  fields.get(out.group_opcode, "group_opcode")
      .get(out.group_start, "group_start")
      .get(out.group_length, "group_length");
  return fields.fault();
}

std::optional<std::string> parse(std::span<const std::byte> content, DataEnd& out) {
  Fields fields(content, "Data End");
  fields.get(out.data_section_crc, "data_section_crc");
  return fields.fault();
}

RecordPrefix parse_prefix(std::span<const std::byte, kRecordPrefixBytes> bytes) {
  RecordPrefix prefix;
  prefix.opcode = std::to_integer<std::uint8_t>(bytes[0]);
  std::memcpy(&prefix.length, bytes.data() + 1, sizeof prefix.length);
  return prefix;
}

}  // namespace tidal::log
