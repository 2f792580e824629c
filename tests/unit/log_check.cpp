#include "log/check.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <string>

#include "log/error.hpp"
#include "log/writer.hpp"
#include "support/log_files.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::log {
namespace {

using LogCheck = testing::ScratchFolder;
using testing::read_log_bytes;
using testing::record_places;
using testing::RecordPlace;
using testing::write_log_bytes;
using testing::write_test_log;

// The error check() gives, or "" when it passes.
std::string fault_of(const std::filesystem::path& file) {
  try {
    check(file);
  } catch (const Error& error) {
    return error.what();
  }
  return "";
}

const RecordPlace& nth(const std::vector<RecordPlace>& places, Opcode opcode, int n = 0) {
  for (const RecordPlace& place : places)
    if (place.opcode == opcode && n-- == 0) return place;
  throw std::runtime_error("no such record in the test log");
}

template <typename T>
void add_to(std::vector<std::byte>& bytes, std::uint64_t at, T amount) {
  T value;
  std::memcpy(&value, bytes.data() + at, sizeof value);
  value += amount;
  std::memcpy(bytes.data() + at, &value, sizeof value);
}

// A summary that is changed on purpose must not be caught by its CRC first: 0 is "none".
void drop_summary_crc(std::vector<std::byte>& bytes) {
  std::memset(bytes.data() + bytes.size() - sizeof kMagic - 4, 0, 4);
}

TEST_F(LogCheck, PassesEveryKindOfLogTheWriterWrites) {
  std::vector<std::pair<std::string, WriterOptions>> kinds = {
      {"zstd", {}},
      {"lz4", {.compression = Compression::Lz4}},
      {"none", {.compression = Compression::None}},
      {"unchunked", {.chunked = false}},
      {"no message indexes", {.message_indexes = false}},
      {"no chunk indexes", {.chunk_indexes = false}},
      {"no statistics", {.statistics = false}},
      {"no summary offsets", {.summary_offsets = false}},
      {"no repeated schemas", {.repeated_schemas = false, .repeated_channels = false}},
      {"padded records", {.record_padding = {std::byte{1}, std::byte{2}}}}};
  for (auto& [name, options] : kinds) {
    write_test_log(file("log.mcap"), 300, options);
    try {
      const CheckSummary summary = check(file("log.mcap"));
      EXPECT_EQ(summary.messages, 300u) << name;
      EXPECT_EQ(summary.bytes, std::filesystem::file_size(file("log.mcap"))) << name;
      if (options.chunked) {
        EXPECT_GT(summary.chunks, 5u) << name;
      }
    } catch (const Error& error) {
      ADD_FAILURE() << name << ": " << error.what();
    }
  }
}

TEST_F(LogCheck, FindsAFlippedByteInAChunkAtTheChunk) {
  for (Compression compression : {Compression::Zstd, Compression::Lz4, Compression::None}) {
    write_test_log(file("log.mcap"), 300, {.compression = compression});
    const RecordPlace chunk = nth(record_places(file("log.mcap")), Opcode::Chunk, 2);
    auto bytes = read_log_bytes(file("log.mcap"));
    bytes[chunk.offset + chunk.length - 30] ^= std::byte{0x10};
    write_log_bytes(file("bad.mcap"), bytes);
    const std::string fault = fault_of(file("bad.mcap"));
    EXPECT_TRUE(
        fault.starts_with(path("bad.mcap") + ": at byte " + std::to_string(chunk.offset) + ": "))
        << fault;
  }
}

TEST_F(LogCheck, FindsAMessageIndexThatIsNotTheChunks) {
  write_test_log(file("log.mcap"), 300);
  const RecordPlace index = nth(record_places(file("log.mcap")), Opcode::MessageIndex, 4);
  auto bytes = read_log_bytes(file("log.mcap"));
  // The first entry's offset: after the prefix, the channel id and the array's length.
  add_to<std::uint64_t>(bytes, index.offset + kRecordPrefixBytes + 2 + 4 + 8, 1);
  write_log_bytes(file("bad.mcap"), bytes);
  const std::string fault = fault_of(file("bad.mcap"));
  EXPECT_NE(fault.find(path("bad.mcap") + ": at byte " + std::to_string(index.offset) +
                       ": the Message Index of channel "),
            std::string::npos)
      << fault;
}

TEST_F(LogCheck, FindsAChunkWhoseTimesDoNotSpanItsMessages) {
  write_test_log(file("log.mcap"), 300);
  const RecordPlace chunk = nth(record_places(file("log.mcap")), Opcode::Chunk, 1);
  auto bytes = read_log_bytes(file("log.mcap"));
  add_to<std::uint64_t>(bytes, chunk.offset + kRecordPrefixBytes, 1);  // message_start_time
  write_log_bytes(file("bad.mcap"), bytes);
  const std::string fault = fault_of(file("bad.mcap"));
  EXPECT_NE(fault.find("at byte " + std::to_string(chunk.offset) + ": "), std::string::npos)
      << fault;
  EXPECT_NE(fault.find("outside the Chunk's times"), std::string::npos) << fault;
}

TEST_F(LogCheck, FindsAFlippedByteInTheSummaryByItsCrc) {
  write_test_log(file("log.mcap"), 300);
  const auto places = record_places(file("log.mcap"));
  const RecordPlace statistics = nth(places, Opcode::Statistics);
  auto bytes = read_log_bytes(file("log.mcap"));
  bytes[statistics.offset + 12] ^= std::byte{1};
  write_log_bytes(file("bad.mcap"), bytes);
  EXPECT_NE(fault_of(file("bad.mcap")).find("summary CRC mismatch"), std::string::npos);
}

TEST_F(LogCheck, FindsStatisticsThatMiscount) {
  write_test_log(file("log.mcap"), 300);
  const RecordPlace statistics = nth(record_places(file("log.mcap")), Opcode::Statistics);
  const std::string at = path("bad.mcap") + ": at byte " + std::to_string(statistics.offset) + ": ";

  auto bytes = read_log_bytes(file("log.mcap"));
  drop_summary_crc(bytes);
  add_to<std::uint64_t>(bytes, statistics.offset + kRecordPrefixBytes, 1);  // message_count
  write_log_bytes(file("bad.mcap"), bytes);
  EXPECT_EQ(fault_of(file("bad.mcap")), at + "the Statistics say 301 messages, the file has 300");

  bytes = read_log_bytes(file("log.mcap"));
  drop_summary_crc(bytes);
  // The last channel's count is the record's last 8 bytes.
  add_to<std::uint64_t>(bytes, statistics.offset + statistics.length - 8, -1);
  write_log_bytes(file("bad.mcap"), bytes);
  EXPECT_EQ(fault_of(file("bad.mcap")),
            at + "the Statistics say 99 messages on channel 3, the file has 100");

  bytes = read_log_bytes(file("log.mcap"));
  drop_summary_crc(bytes);
  // chunk_count: after message_count (8), schema_count (2), channel, attachment, metadata (4 each)
  add_to<std::uint32_t>(bytes, statistics.offset + kRecordPrefixBytes + 8 + 2 + 4 + 4 + 4, 1);
  write_log_bytes(file("bad.mcap"), bytes);
  EXPECT_NE(fault_of(file("bad.mcap")).find(at + "the Statistics say "), std::string::npos);
  EXPECT_NE(fault_of(file("bad.mcap")).find(" chunks, the file has "), std::string::npos);
}

TEST_F(LogCheck, FindsChunkIndexesThatAreNotTheChunks) {
  write_test_log(file("log.mcap"), 300);
  const RecordPlace index = nth(record_places(file("log.mcap")), Opcode::ChunkIndex, 3);
  const std::string at = ": at byte " + std::to_string(index.offset) + ": ";

  auto bytes = read_log_bytes(file("log.mcap"));
  drop_summary_crc(bytes);
  add_to<std::uint64_t>(bytes, index.offset + kRecordPrefixBytes + 16, 1);  // chunk_start_offset
  write_log_bytes(file("bad.mcap"), bytes);
  EXPECT_NE(fault_of(file("bad.mcap")).find(at + "a Chunk Index points at byte"), std::string::npos)
      << fault_of(file("bad.mcap"));

  bytes = read_log_bytes(file("log.mcap"));
  drop_summary_crc(bytes);
  add_to<std::uint64_t>(bytes, index.offset + index.length - 16, 1);  // compressed_size
  write_log_bytes(file("bad.mcap"), bytes);
  EXPECT_NE(fault_of(file("bad.mcap")).find(at + "the Chunk Index of the Chunk at byte"),
            std::string::npos);
  EXPECT_NE(fault_of(file("bad.mcap")).find("the wrong compressed size"), std::string::npos);

  bytes = read_log_bytes(file("log.mcap"));
  drop_summary_crc(bytes);
  add_to<std::uint64_t>(bytes, index.offset + index.length - 8 - 8 - 4 - 4 - 8, 1);
  write_log_bytes(file("bad.mcap"), bytes);  // message_index_length (before "zstd" and the sizes)
  EXPECT_NE(fault_of(file("bad.mcap")).find("the wrong Message Index length"), std::string::npos)
      << fault_of(file("bad.mcap"));
}

TEST_F(LogCheck, FindsSummaryOffsetsThatMissTheirGroup) {
  write_test_log(file("log.mcap"), 300);
  const RecordPlace group = nth(record_places(file("log.mcap")), Opcode::SummaryOffset, 1);
  auto bytes = read_log_bytes(file("log.mcap"));
  drop_summary_crc(bytes);
  add_to<std::uint64_t>(bytes, group.offset + kRecordPrefixBytes + 1 + 8, 9);  // group_length
  write_log_bytes(file("bad.mcap"), bytes);
  const std::string fault = fault_of(file("bad.mcap"));
  EXPECT_NE(fault.find(": at byte " + std::to_string(group.offset) + ": the Summary Offset of the"),
            std::string::npos)
      << fault;
}

TEST_F(LogCheck, FindsAttachmentAndMetadataIndexesThatMissTheirRecord) {
  write_test_log(file("log.mcap"), 30);
  const auto places = record_places(file("log.mcap"));
  for (Opcode opcode : {Opcode::AttachmentIndex, Opcode::MetadataIndex}) {
    const RecordPlace index = nth(places, opcode);
    auto bytes = read_log_bytes(file("log.mcap"));
    drop_summary_crc(bytes);
    add_to<std::uint64_t>(bytes, index.offset + kRecordPrefixBytes + 8, 1);  // length
    write_log_bytes(file("bad.mcap"), bytes);
    EXPECT_NE(fault_of(file("bad.mcap"))
                  .find(": at byte " + std::to_string(index.offset) + ": a" +
                        (opcode == Opcode::AttachmentIndex ? "n Attachment" : " Metadata") +
                        " Index that does not match"),
              std::string::npos)
        << fault_of(file("bad.mcap"));
  }
}

TEST_F(LogCheck, RefusesTheLogCutAtEveryByte) {
  write_test_log(file("log.mcap"), 30);
  const auto bytes = read_log_bytes(file("log.mcap"));
  for (std::size_t cut = 0; cut < bytes.size(); ++cut) {
    write_log_bytes(file("cut.mcap"), std::span(bytes).first(cut));
    const std::string fault = fault_of(file("cut.mcap"));
    ASSERT_TRUE(fault.starts_with(path("cut.mcap") + ": ")) << "cut at " << cut << ": " << fault;
    ASSERT_EQ(fault.find('\n'), std::string::npos) << fault;
  }
}

TEST_F(LogCheck, RefusesTheLogWithAnyOneByteFlipped) {
  write_test_log(file("log.mcap"), 30);
  const auto bytes = read_log_bytes(file("log.mcap"));
  for (std::size_t at = 0; at < bytes.size(); ++at) {
    auto flipped = bytes;
    flipped[at] ^= static_cast<std::byte>(1u << (at % 8));
    write_log_bytes(file("flipped.mcap"), flipped);
    const std::string fault = fault_of(file("flipped.mcap"));
    ASSERT_TRUE(fault.starts_with(path("flipped.mcap") + ": ")) << "byte " << at << " flipped";
  }
}

TEST_F(LogCheck, NamesAMissingFileAFolderAndAnEmptyFile) {
  EXPECT_TRUE(fault_of(file("none.mcap")).starts_with(path("none.mcap") + ": "));
  EXPECT_TRUE(fault_of(folder_).starts_with(folder_.string() + ": "));
  write_log_bytes(file("empty.mcap"), {});
  EXPECT_EQ(fault_of(file("empty.mcap")),
            path("empty.mcap") + ": at byte 0: empty file (0 bytes), not an MCAP log");
}

}  // namespace
}  // namespace tidal::log
