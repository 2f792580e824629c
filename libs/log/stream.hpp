// Every record of an MCAP file in file order, as a streamed reader sees them, each checked.
//
//   log::RecordStream stream("run.mcap");
//   while (const log::Record* record = stream.next()) {
//     if (const auto* message = std::get_if<log::Message>(record)) use(*message);
//   }
//
// A Chunk is returned, then (with open_chunks) the Schema, Channel and Message records it
// holds, then the records after it. Checked on the way: the magic at both ends, the Header
// first, every length against the bytes that are there, every CRC that is not 0 (chunks,
// attachments, the data section at Data End, the summary at the Footer), the Footer last.
// Records of unknown opcodes are skipped, and so are bytes after the known fields of a
// record (a later version of the format may add some).
// A RecordStream belongs to one thread. The constructor and next() throw Error naming the
// file, the byte offset and the fault, on any damage: a stream never returns a record of a
// file it has found damaged before that record.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <variant>
#include <vector>

#include "log/compression.hpp"
#include "log/file.hpp"
#include "log/records.hpp"

namespace tidal::log {

using Record = std::variant<Header, Footer, Schema, Channel, Message, Chunk, MessageIndex,
                            ChunkIndex, Attachment, AttachmentIndex, Statistics, Metadata,
                            MetadataIndex, SummaryOffset, DataEnd>;

// The opcode of a record: the alternatives of Record are in opcode order.
inline Opcode opcode_of(const Record& record) {
  return static_cast<Opcode>(record.index() + 1);
}
static_assert(std::variant_size_v<Record> == static_cast<std::size_t>(Opcode::DataEnd));

struct StreamOptions {
  // Also return the records inside each chunk (decompressed, CRC checked).
  bool open_chunks = true;
  // A chunk that declares more bytes uncompressed is refused (no allocation of that size).
  std::uint64_t max_chunk_bytes = std::uint64_t{1} << 30;
};

class RecordStream {
 public:
  // Opens `file` and checks its leading magic.
  explicit RecordStream(std::filesystem::path file, StreamOptions options = {});

  // The next record, or nullptr after the Footer and the closing magic. Views in it
  // (Message::data, Chunk::records) are valid until the next call.
  const Record* next();

  // Where the record next() returned last starts in the file (for a record inside a chunk:
  // where that chunk starts), and its bytes, opcode and length prefix included.
  std::uint64_t record_offset() const { return record_offset_; }
  std::uint64_t record_length() const { return record_length_; }
  // For a record inside a chunk, where it starts in the chunk's uncompressed records.
  std::optional<std::uint64_t> offset_in_chunk() const { return offset_in_chunk_; }
  const std::filesystem::path& file() const { return input_.path(); }

 private:
  const Record* next_in_chunk();
  const Record* next_in_file();
  void open_chunk(const Chunk& chunk);
  [[noreturn]] void fail(std::uint64_t offset, const std::string& fault) const;

  StreamOptions options_;
  InputFile input_;
  Decompressor decompressor_;
  std::uint64_t position_ = 0;  // next byte of the file to read
  bool started_ = false;
  bool finished_ = false;
  std::uint32_t data_crc_ = 0;                 // of the bytes before Data End
  bool data_crc_open_ = true;                  // until Data End
  std::optional<std::uint64_t> summary_from_;  // the byte after Data End
  std::uint32_t summary_crc_ = 0;              // of the bytes since then

  std::vector<std::byte> content_;  // the last record read from the file
  std::vector<std::byte> chunk_records_;
  std::span<const std::byte>
      chunk_view_;  // the open chunk's records (in content_ or chunk_records_)
  std::size_t chunk_position_ = 0;
  bool in_chunk_ = false;
  std::uint64_t chunk_offset_ = 0;
  std::uint64_t chunk_length_ = 0;

  Record record_;
  std::uint64_t record_offset_ = 0;
  std::uint64_t record_length_ = 0;
  std::optional<std::uint64_t> offset_in_chunk_;
};

// The records of a chunk, uncompressed: `chunk.records` itself when uncompressed, else
// decompressed into `storage`. Checks the declared size (at most max_chunk_bytes) and the
// CRC. Returns nullopt on success, else what is wrong.
std::optional<std::string> open_chunk_records(const Chunk& chunk, std::uint64_t max_chunk_bytes,
                                              Decompressor& decompressor,
                                              std::vector<std::byte>& storage,
                                              std::span<const std::byte>& records);

// One record inside a chunk's records: where it starts, its opcode and content.
struct ChunkRecord {
  std::size_t offset = 0;
  std::uint8_t opcode = 0;
  std::span<const std::byte> content;
};
// The record at `offset` of a chunk's uncompressed `records`, or the fault ("a Message
// record of 80 bytes, but the chunk has 12 left"); `offset` moves past it.
std::optional<std::string> next_chunk_record(std::span<const std::byte> records,
                                             std::size_t& offset, ChunkRecord& out);

// Parses the record `opcode` in `content` into `out`, if it is one of the Record types;
// false for opcodes MCAP does not know. Throws nothing; the fault goes to `fault`.
bool parse_record(std::uint8_t opcode, std::span<const std::byte> content, Record& out,
                  std::optional<std::string>& fault);

}  // namespace tidal::log
