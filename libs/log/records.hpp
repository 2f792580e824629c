// The records of an MCAP file (https://mcap.dev/spec, major version 0) and their bytes:
// each record is <opcode u8><content length u64><content>, integers little-endian, strings
// and maps with a u32 byte length, timestamps in nanoseconds.
//
//   std::vector<std::byte> bytes;
//   log::append_record(bytes, log::Schema{.id = 1, .name = "a/msg/B", .encoding = "ros2msg"});
//   log::Schema schema;
//   if (auto fault = log::parse(content, schema)) { ... }   // content: the bytes after the length
//
// Parsing checks every length against the bytes it has (no read past them, no allocation
// beyond them) and ignores bytes after the known fields: a later version of the format may
// add fields at the end of a record. Every function may be called from any thread; none
// throws but for std::bad_alloc.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace tidal::log {

enum class Opcode : std::uint8_t {
  Header = 0x01,
  Footer = 0x02,
  Schema = 0x03,
  Channel = 0x04,
  Message = 0x05,
  Chunk = 0x06,
  MessageIndex = 0x07,
  ChunkIndex = 0x08,
  Attachment = 0x09,
  AttachmentIndex = 0x0A,
  Statistics = 0x0B,
  Metadata = 0x0C,
  MetadataIndex = 0x0D,
  SummaryOffset = 0x0E,
  DataEnd = 0x0F,
};

// "Schema", "Chunk Index", ... or "unknown (0x80)": for error messages.
std::string opcode_name(std::uint8_t opcode);

// The 8 bytes at the start and at the end of every MCAP file.
inline constexpr std::byte kMagic[8] = {std::byte{0x89}, std::byte{'M'}, std::byte{'C'},
                                        std::byte{'A'},  std::byte{'P'}, std::byte{'0'},
                                        std::byte{'\r'}, std::byte{'\n'}};
inline constexpr std::size_t kRecordPrefixBytes = 1 + 8;  // opcode, content length
inline constexpr std::size_t kFooterContentBytes = 8 + 8 + 4;
inline constexpr std::size_t kFooterRecordBytes = kRecordPrefixBytes + kFooterContentBytes;

// CRC-32 (IEEE, as zlib computes it) of `bytes`, continuing from `crc` (0 to start).
std::uint32_t crc32(std::span<const std::byte> bytes, std::uint32_t crc = 0);
// The CRC of bytes A then B from crc32(A), crc32(B) and B's length, without reading them.
std::uint32_t crc32_combine(std::uint32_t crc_a, std::uint32_t crc_b, std::uint64_t length_b);

using StringMap = std::map<std::string, std::string>;

struct Header {
  std::string profile;  // "ros2" for Tidal's logs
  std::string library;
};

struct Footer {
  std::uint64_t summary_start = 0;         // file offset of the summary section; 0: none
  std::uint64_t summary_offset_start = 0;  // file offset of the Summary Offset records; 0: none
  std::uint32_t summary_crc = 0;           // 0: not available
};

struct Schema {
  std::uint16_t id = 0;  // never 0
  std::string name;      // "tidal_msgs/msg/SurrogateSample"
  std::string encoding;  // "ros2msg"; "" for none
  std::vector<std::byte> data;
};

struct Channel {
  std::uint16_t id = 0;
  std::uint16_t schema_id = 0;  // 0: no schema
  std::string topic;
  std::string message_encoding;  // "cdr"
  StringMap metadata;
};

// A view: `data` points into the caller's bytes.
struct Message {
  std::uint16_t channel_id = 0;
  std::uint32_t sequence = 0;
  std::uint64_t log_time_ns = 0;
  std::uint64_t publish_time_ns = 0;
  std::span<const std::byte> data;
};

// A view: `records` points into the caller's bytes (compressed as `compression` says).
struct Chunk {
  std::uint64_t message_start_time_ns = 0;  // 0 when the chunk holds no message
  std::uint64_t message_end_time_ns = 0;
  std::uint64_t uncompressed_size = 0;
  std::uint32_t uncompressed_crc = 0;  // 0: not available
  std::string compression;             // "", "zstd" or "lz4"
  std::span<const std::byte> records;
};

struct MessageIndexEntry {
  std::uint64_t log_time_ns = 0;
  std::uint64_t offset = 0;  // of the Message record in the uncompressed chunk records
  bool operator==(const MessageIndexEntry&) const = default;
};

struct MessageIndex {
  std::uint16_t channel_id = 0;
  std::vector<MessageIndexEntry> records;
};

struct ChunkIndex {
  std::uint64_t message_start_time_ns = 0;
  std::uint64_t message_end_time_ns = 0;
  std::uint64_t chunk_start_offset = 0;  // file offset of the Chunk record
  std::uint64_t chunk_length = 0;        // bytes of the Chunk record, prefix included
  std::map<std::uint16_t, std::uint64_t> message_index_offsets;  // channel: file offset
  std::uint64_t message_index_length = 0;  // bytes of the Message Index records after the chunk
  std::string compression;
  std::uint64_t compressed_size = 0;
  std::uint64_t uncompressed_size = 0;
};

struct Attachment {
  std::uint64_t log_time_ns = 0;
  std::uint64_t create_time_ns = 0;
  std::string name;
  std::string media_type;  // "text/plain"
  std::vector<std::byte> data;
  std::uint32_t crc = 0;  // of the fields before it; append_record computes it
};

struct AttachmentIndex {
  std::uint64_t offset = 0;  // file offset of the Attachment record
  std::uint64_t length = 0;  // bytes of the Attachment record, prefix included
  std::uint64_t log_time_ns = 0;
  std::uint64_t create_time_ns = 0;
  std::uint64_t data_size = 0;
  std::string name;
  std::string media_type;
};

struct Statistics {
  std::uint64_t message_count = 0;
  std::uint16_t schema_count = 0;
  std::uint32_t channel_count = 0;
  std::uint32_t attachment_count = 0;
  std::uint32_t metadata_count = 0;
  std::uint32_t chunk_count = 0;
  std::uint64_t message_start_time_ns = 0;  // 0 when the file holds no message
  std::uint64_t message_end_time_ns = 0;
  std::map<std::uint16_t, std::uint64_t> channel_message_counts;

  // One more message of `channel_id` logged at `log_time_ns`: counts and time range.
  void count_message(std::uint16_t channel_id, std::uint64_t log_time_ns) {
    message_start_time_ns =
        message_count == 0 ? log_time_ns : std::min(message_start_time_ns, log_time_ns);
    message_end_time_ns =
        message_count == 0 ? log_time_ns : std::max(message_end_time_ns, log_time_ns);
    ++message_count;
    ++channel_message_counts[channel_id];
  }
};

struct Metadata {
  std::string name;
  StringMap metadata;
};

struct MetadataIndex {
  std::uint64_t offset = 0;  // file offset of the Metadata record
  std::uint64_t length = 0;  // bytes of the Metadata record, prefix included
  std::string name;
};

struct SummaryOffset {
  std::uint8_t group_opcode = 0;
  std::uint64_t group_start = 0;   // file offset of the group's first record
  std::uint64_t group_length = 0;  // bytes of the group's records
};

struct DataEnd {
  std::uint32_t data_section_crc = 0;  // of every byte before this record; 0: not available
};

// Appends the whole record to `out`: opcode, content length, fields, then `padding` (extra
// bytes after the known fields, as a later writer's new fields would be; empty but in the
// conformance tests). Messages, chunks, footers and Data End records take no padding: the
// format cannot extend them. Returns the bytes appended.
std::size_t append_record(std::vector<std::byte>& out, const Header& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const Footer& record);
std::size_t append_record(std::vector<std::byte>& out, const Schema& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const Channel& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const Message& record);
std::size_t append_record(std::vector<std::byte>& out, const Chunk& record);
std::size_t append_record(std::vector<std::byte>& out, const MessageIndex& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const ChunkIndex& record,
                          std::span<const std::byte> padding = {});
// Computes the record's CRC from its fields (record.crc is not read).
std::size_t append_record(std::vector<std::byte>& out, const Attachment& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const AttachmentIndex& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const Statistics& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const Metadata& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const MetadataIndex& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const SummaryOffset& record,
                          std::span<const std::byte> padding = {});
std::size_t append_record(std::vector<std::byte>& out, const DataEnd& record);

// Appends a Message record up to its data, for the record.data.size() bytes that the caller
// writes next (so a large message is not copied); record.data is not read. Returns the bytes
// appended.
std::size_t append_message_prefix(std::vector<std::byte>& out, const Message& record);
// Appends a Chunk record up to its `records` bytes, for `records_size` bytes that the caller
// writes next (so a large chunk is not copied); record.records is not read.
void append_chunk_prefix(std::vector<std::byte>& out, const Chunk& record,
                         std::uint64_t records_size);

// Parses a record's content (the bytes after its length). Returns nullopt on success, else
// what is wrong, e.g. "Channel: the topic needs 12 bytes, 3 are left". Views (Message::data,
// Chunk::records) point into `content`. Attachment::crc is the stored CRC; check it with
// attachment_crc_matches().
std::optional<std::string> parse(std::span<const std::byte> content, Header& out);
std::optional<std::string> parse(std::span<const std::byte> content, Footer& out);
std::optional<std::string> parse(std::span<const std::byte> content, Schema& out);
std::optional<std::string> parse(std::span<const std::byte> content, Channel& out);
std::optional<std::string> parse(std::span<const std::byte> content, Message& out);
std::optional<std::string> parse(std::span<const std::byte> content, Chunk& out);
std::optional<std::string> parse(std::span<const std::byte> content, MessageIndex& out);
std::optional<std::string> parse(std::span<const std::byte> content, ChunkIndex& out);
std::optional<std::string> parse(std::span<const std::byte> content, Attachment& out);
std::optional<std::string> parse(std::span<const std::byte> content, AttachmentIndex& out);
std::optional<std::string> parse(std::span<const std::byte> content, Statistics& out);
std::optional<std::string> parse(std::span<const std::byte> content, Metadata& out);
std::optional<std::string> parse(std::span<const std::byte> content, MetadataIndex& out);
std::optional<std::string> parse(std::span<const std::byte> content, SummaryOffset& out);
std::optional<std::string> parse(std::span<const std::byte> content, DataEnd& out);

// Whether the CRC stored in an Attachment record's `content` is 0 or matches its fields.
bool attachment_crc_matches(std::span<const std::byte> content, const Attachment& parsed);

// The opcode and content length at the start of `bytes` (at least kRecordPrefixBytes).
struct RecordPrefix {
  std::uint8_t opcode = 0;
  std::uint64_t length = 0;
};
RecordPrefix parse_prefix(std::span<const std::byte, kRecordPrefixBytes> bytes);

}  // namespace tidal::log
