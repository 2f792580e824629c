#include "log/stream.hpp"

#include <algorithm>
#include <cstring>
#include <string>

#include "log/error.hpp"

namespace tidal::log {

namespace {

template <typename T>
bool parse_as(std::span<const std::byte> content, Record& out, std::optional<std::string>& fault) {
  T record;
  fault = parse(content, record);
  if (!fault) out = std::move(record);
  return true;
}

bool is_magic(std::span<const std::byte> bytes) {
  return bytes.size() == sizeof kMagic && std::memcmp(bytes.data(), kMagic, sizeof kMagic) == 0;
}

std::string at(std::uint64_t offset) {
  return "at byte " + std::to_string(offset);
}

}  // namespace

bool parse_record(std::uint8_t opcode, std::span<const std::byte> content, Record& out,
                  std::optional<std::string>& fault) {
  switch (static_cast<Opcode>(opcode)) {
    case Opcode::Header:
      return parse_as<Header>(content, out, fault);
    case Opcode::Footer:
      return parse_as<Footer>(content, out, fault);
    case Opcode::Schema:
      return parse_as<Schema>(content, out, fault);
    case Opcode::Channel:
      return parse_as<Channel>(content, out, fault);
    case Opcode::Message:
      return parse_as<Message>(content, out, fault);
    case Opcode::Chunk:
      return parse_as<Chunk>(content, out, fault);
    case Opcode::MessageIndex:
      return parse_as<MessageIndex>(content, out, fault);
    case Opcode::ChunkIndex:
      return parse_as<ChunkIndex>(content, out, fault);
    case Opcode::Attachment:
      if (!parse_as<Attachment>(content, out, fault) || fault) return true;
      if (!attachment_crc_matches(content, std::get<Attachment>(out)))
        fault = "Attachment: CRC mismatch (the record says " +
                std::to_string(std::get<Attachment>(out).crc) + ")";
      return true;
    case Opcode::AttachmentIndex:
      return parse_as<AttachmentIndex>(content, out, fault);
    case Opcode::Statistics:
      return parse_as<Statistics>(content, out, fault);
    case Opcode::Metadata:
      return parse_as<Metadata>(content, out, fault);
    case Opcode::MetadataIndex:
      return parse_as<MetadataIndex>(content, out, fault);
    case Opcode::SummaryOffset:
      return parse_as<SummaryOffset>(content, out, fault);
    case Opcode::DataEnd:
      return parse_as<DataEnd>(content, out, fault);
  }
  return false;
}

RecordStream::RecordStream(std::filesystem::path file, StreamOptions options)
    : options_(options), input_(std::move(file)) {
  if (input_.size() == 0) fail(0, "empty file (0 bytes), not an MCAP log");
  std::byte magic[sizeof kMagic];
  if (input_.size() < sizeof magic) fail(0, "not an MCAP file: too short for the MCAP magic");
  input_.read_at(0, magic);
  if (!is_magic(magic)) fail(0, "not an MCAP file: it does not start with the MCAP magic");
  data_crc_ = crc32(magic);
  position_ = sizeof magic;
}

void RecordStream::fail(std::uint64_t offset, const std::string& fault) const {
  throw Error(input_.path(), at(offset) + ": " + fault);
}

const Record* RecordStream::next() {
  offset_in_chunk_.reset();
  if (in_chunk_) {
    if (const Record* record = next_in_chunk()) return record;
  }
  if (finished_) return nullptr;
  return next_in_file();
}

const Record* RecordStream::next_in_file() {
  for (;;) {
    const std::uint64_t offset = position_;
    const std::uint64_t left = input_.size() - position_;
    if (left < kRecordPrefixBytes)
      fail(offset, "truncated: the file ends before a Footer (" + std::to_string(left) +
                       " bytes left, not a whole record)");
    std::byte prefix_bytes[kRecordPrefixBytes];
    input_.read_at(offset, prefix_bytes);
    const RecordPrefix prefix = parse_prefix(prefix_bytes);
    if (prefix.length > left - kRecordPrefixBytes)
      fail(offset, "truncated: a " + opcode_name(prefix.opcode) + " record of " +
                       std::to_string(prefix.length) + " bytes, but the file has " +
                       std::to_string(left - kRecordPrefixBytes) + " left");
    content_.resize(static_cast<std::size_t>(prefix.length));
    input_.read_at(offset + kRecordPrefixBytes, content_);
    position_ = offset + kRecordPrefixBytes + prefix.length;

    const auto opcode = static_cast<Opcode>(prefix.opcode);
    if (!started_ && opcode != Opcode::Header)
      fail(offset, "the first record is a " + opcode_name(prefix.opcode) + ", not a Header");
    started_ = true;
    if (opcode == Opcode::DataEnd && data_crc_open_) {
      data_crc_open_ = false;  // the Data End record checks the bytes before it
    } else if (data_crc_open_) {
      data_crc_ = crc32(content_, crc32(prefix_bytes, data_crc_));
    } else if (opcode != Opcode::Footer) {
      summary_crc_ = crc32(content_, crc32(prefix_bytes, summary_crc_));
    }

    std::optional<std::string> fault;
    if (!parse_record(prefix.opcode, content_, record_, fault)) continue;  // unknown: skip
    if (fault) fail(offset, *fault);
    record_offset_ = offset;
    record_length_ = kRecordPrefixBytes + prefix.length;

    if (const auto* data_end = std::get_if<DataEnd>(&record_)) {
      if (data_end->data_section_crc != 0 && data_end->data_section_crc != data_crc_)
        fail(offset, "data section CRC mismatch: Data End says " +
                         std::to_string(data_end->data_section_crc) + ", the bytes give " +
                         std::to_string(data_crc_));
      summary_from_ = position_;
    } else if (const auto* footer = std::get_if<Footer>(&record_)) {
      if (data_crc_open_) fail(offset, "no Data End record before the Footer");
      if (prefix.length != kFooterContentBytes)
        fail(offset, "the Footer has " + std::to_string(prefix.length) + " bytes, not 20");
      std::byte magic[sizeof kMagic];
      if (input_.size() - position_ != sizeof magic)
        fail(position_, input_.size() - position_ < sizeof magic
                            ? "truncated: the closing MCAP magic is missing"
                            : "bytes after the Footer where only the closing magic belongs");
      input_.read_at(position_, magic);
      if (!is_magic(magic)) fail(position_, "the closing MCAP magic is wrong");
      if (summary_from_ && footer->summary_start != 0 && footer->summary_start != *summary_from_)
        fail(offset, "the Footer's summary_start " + std::to_string(footer->summary_start) +
                         " is not where the summary starts (" + std::to_string(*summary_from_) +
                         ")");
      if (summary_from_ && footer->summary_crc != 0) {
        const std::uint32_t crc = crc32(std::span(prefix_bytes), summary_crc_);
        const std::uint32_t all = crc32(std::span<const std::byte>(content_).first(16), crc);
        if (all != footer->summary_crc)
          fail(offset, "summary CRC mismatch: the Footer says " +
                           std::to_string(footer->summary_crc) + ", the bytes give " +
                           std::to_string(all));
      }
      finished_ = true;
    } else if (const auto* chunk = std::get_if<Chunk>(&record_)) {
      if (options_.open_chunks) open_chunk(*chunk);
    }
    return &record_;
  }
}

std::optional<std::string> open_chunk_records(const Chunk& chunk, std::uint64_t max_chunk_bytes,
                                              Decompressor& decompressor,
                                              std::vector<std::byte>& storage,
                                              std::span<const std::byte>& records) {
  if (chunk.uncompressed_size > max_chunk_bytes)
    return "the Chunk declares " + std::to_string(chunk.uncompressed_size) +
           " bytes uncompressed, over the reader's limit of " + std::to_string(max_chunk_bytes);
  if (chunk.compression.empty()) {
    if (chunk.records.size() != chunk.uncompressed_size)
      return "the Chunk holds " + std::to_string(chunk.records.size()) +
             " bytes of uncompressed records but declares " +
             std::to_string(chunk.uncompressed_size);
    records = chunk.records;
  } else {
    if (auto fault = decompressor.decompress(chunk.compression, chunk.records,
                                             chunk.uncompressed_size, storage))
      return "the Chunk: " + *fault;
    records = storage;
  }
  if (chunk.uncompressed_crc != 0) {
    const std::uint32_t crc = crc32(records);
    if (crc != chunk.uncompressed_crc)
      return "chunk CRC mismatch: the Chunk says " + std::to_string(chunk.uncompressed_crc) +
             ", its records give " + std::to_string(crc);
  }
  return std::nullopt;
}

std::optional<std::string> next_chunk_record(std::span<const std::byte> records,
                                             std::size_t& offset, ChunkRecord& out) {
  const std::size_t left = records.size() - offset;
  const std::string where = "in the Chunk, at record byte " + std::to_string(offset) + ": ";
  if (left < kRecordPrefixBytes)
    return where + "a partial record (" + std::to_string(left) + " bytes)";
  const RecordPrefix prefix = parse_prefix(records.subspan(offset).first<kRecordPrefixBytes>());
  if (prefix.length > left - kRecordPrefixBytes)
    return where + "a " + opcode_name(prefix.opcode) + " record of " +
           std::to_string(prefix.length) + " bytes, but the chunk has " +
           std::to_string(left - kRecordPrefixBytes) + " left";
  out.offset = offset;
  out.opcode = prefix.opcode;
  out.content =
      records.subspan(offset + kRecordPrefixBytes, static_cast<std::size_t>(prefix.length));
  offset += kRecordPrefixBytes + static_cast<std::size_t>(prefix.length);
  const auto opcode = static_cast<Opcode>(prefix.opcode);
  if (prefix.opcode >= 1 && prefix.opcode <= 0x0F && opcode != Opcode::Schema &&
      opcode != Opcode::Channel && opcode != Opcode::Message)
    return where + "a " + opcode_name(prefix.opcode) +
           " record; a chunk holds only Schema, Channel and Message records";
  return std::nullopt;
}

void RecordStream::open_chunk(const Chunk& chunk) {
  if (auto fault = open_chunk_records(chunk, options_.max_chunk_bytes, decompressor_,
                                      chunk_records_, chunk_view_))
    fail(record_offset_, *fault);
  chunk_position_ = 0;
  chunk_offset_ = record_offset_;
  chunk_length_ = record_length_;
  in_chunk_ = true;
}

const Record* RecordStream::next_in_chunk() {
  while (chunk_position_ < chunk_view_.size()) {
    ChunkRecord inner;
    if (auto fault = next_chunk_record(chunk_view_, chunk_position_, inner))
      fail(chunk_offset_, *fault);
    std::optional<std::string> fault;
    if (!parse_record(inner.opcode, inner.content, record_, fault)) continue;  // unknown: skip
    if (fault)
      fail(chunk_offset_,
           "in the Chunk, at record byte " + std::to_string(inner.offset) + ": " + *fault);
    record_offset_ = chunk_offset_;
    record_length_ = chunk_length_;
    offset_in_chunk_ = inner.offset;
    return &record_;
  }
  in_chunk_ = false;
  return nullptr;
}

}  // namespace tidal::log
