#include "log/stream.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>

#include "log/error.hpp"
#include "log/writer.hpp"
#include "support/log_files.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::log {
namespace {

using LogStream = testing::ScratchFolder;

template <typename Call>
std::string error_of(Call call) {
  try {
    call();
  } catch (const Error& error) {
    return error.what();
  }
  return "";
}

using testing::read_log_bytes;
using testing::write_log_bytes;

// Reads every record; the number of messages.
int count_messages(const std::filesystem::path& file) {
  RecordStream stream(file);
  int messages = 0;
  while (const Record* record = stream.next()) messages += std::holds_alternative<Message>(*record);
  return messages;
}

// A complete file by hand: magic, header, `records`, Data End, Footer (CRCs 0), magic.
std::vector<std::byte> file_of(const std::vector<std::byte>& records) {
  std::vector<std::byte> out(std::begin(kMagic), std::end(kMagic));
  append_record(out, Header{"", "hand"});
  out.insert(out.end(), records.begin(), records.end());
  append_record(out, DataEnd{0});
  append_record(out, Footer{0, 0, 0});
  out.insert(out.end(), std::begin(kMagic), std::end(kMagic));
  return out;
}

TEST_F(LogStream, ReturnsChunksAndTheRecordsTheyHold) {
  {
    Writer writer(file("a.mcap"), {.compression = Compression::Zstd});
    const auto channel = writer.add_channel("/a", writer.add_schema("s", "x-text", {}), "x-raw");
    const std::vector<std::byte> data(5, std::byte{7});
    writer.write({channel, 1, 10, 9, data});
    writer.write({channel, 2, 11, 10, data});
    writer.close();
  }
  RecordStream stream(file("a.mcap"));
  std::vector<std::string> seen;
  while (const Record* record = stream.next()) {
    const std::string name = opcode_name(static_cast<std::uint8_t>(opcode_of(*record)));
    seen.push_back(name + (stream.offset_in_chunk() ? " in chunk" : ""));
  }
  const std::vector<std::string> expected = {"Header",
                                             "Chunk",
                                             "Schema in chunk",
                                             "Channel in chunk",
                                             "Message in chunk",
                                             "Message in chunk",
                                             "Message Index",
                                             "Data End",
                                             "Schema",
                                             "Channel",
                                             "Statistics",
                                             "Chunk Index",
                                             "Summary Offset",
                                             "Summary Offset",
                                             "Summary Offset",
                                             "Summary Offset",
                                             "Footer"};
  EXPECT_EQ(seen, expected);
  EXPECT_EQ(stream.next(), nullptr);
}

TEST_F(LogStream, SkipsUnknownRecordsAndBytesAfterKnownFields) {
  std::vector<std::byte> records;
  records.push_back(std::byte{0x80});  // an application's record
  const std::uint64_t length = 3;
  const auto* length_bytes = reinterpret_cast<const std::byte*>(&length);
  records.insert(records.end(), length_bytes, length_bytes + 8);
  records.insert(records.end(), {std::byte{1}, std::byte{2}, std::byte{3}});
  const std::vector<std::byte> padding = {std::byte{0x01}, std::byte{0xff}};
  append_record(records, Channel{1, 0, "/a", "json", {}}, padding);
  append_record(records, Message{1, 0, 5, 5, {}});
  write_log_bytes(file("b.mcap"), file_of(records));
  EXPECT_EQ(count_messages(file("b.mcap")), 1);
}

TEST_F(LogStream, ChecksTheDataSectionCrc) {
  {
    Writer writer(file("c.mcap"), {.chunked = false});
    const std::vector<std::byte> data = {std::byte{0x55}, std::byte{0x66}};
    writer.write({writer.add_channel("/a", 0, "x-raw"), 0, 1, 1, data});
    writer.close();
  }
  auto bytes = read_log_bytes(file("c.mcap"));
  const auto at = std::ranges::search(bytes, std::vector{std::byte{0x55}, std::byte{0x66}}).begin();
  *at ^= std::byte{1};
  write_log_bytes(file("c.mcap"), bytes);
  const std::string fault = error_of([&] { count_messages(file("c.mcap")); });
  EXPECT_NE(fault.find("data section CRC mismatch"), std::string::npos) << fault;
}

TEST_F(LogStream, ChecksTheSummaryCrc) {
  { Writer writer(file("d.mcap")); }
  auto bytes = read_log_bytes(file("d.mcap"));
  bytes[bytes.size() - kFooterRecordBytes - 8 - 1] ^= std::byte{1};  // the last summary byte
  write_log_bytes(file("d.mcap"), bytes);
  const std::string fault = error_of([&] { count_messages(file("d.mcap")); });
  EXPECT_NE(fault.find("summary CRC mismatch"), std::string::npos) << fault;
}

TEST_F(LogStream, RefusesARecordLongerThanTheFile) {
  std::vector<std::byte> bytes(std::begin(kMagic), std::end(kMagic));
  bytes.push_back(std::byte{0x01});
  const std::uint64_t length = std::uint64_t{1} << 60;
  const auto* length_bytes = reinterpret_cast<const std::byte*>(&length);
  bytes.insert(bytes.end(), length_bytes, length_bytes + 8);
  write_log_bytes(file("e.mcap"), bytes);
  EXPECT_EQ(error_of([&] { count_messages(file("e.mcap")); }),
            path("e.mcap") +
                ": at byte 8: truncated: a Header record of 1152921504606846976 "
                "bytes, but the file has 0 left");
}

TEST_F(LogStream, RefusesAFileWithoutDataEnd) {
  std::vector<std::byte> bytes(std::begin(kMagic), std::end(kMagic));
  append_record(bytes, Header{"", ""});
  append_record(bytes, Footer{0, 0, 0});
  bytes.insert(bytes.end(), std::begin(kMagic), std::end(kMagic));
  write_log_bytes(file("f.mcap"), bytes);
  const std::string fault = error_of([&] { count_messages(file("f.mcap")); });
  EXPECT_NE(fault.find("no Data End record"), std::string::npos) << fault;
}

TEST_F(LogStream, RefusesRecordsAChunkMustNotHold) {
  std::vector<std::byte> inner;
  append_record(inner, Attachment{1, 1, "a", "b", {}, 0});
  std::vector<std::byte> records;
  append_record(records, Chunk{0, 0, inner.size(), crc32(inner), "", inner});
  write_log_bytes(file("g.mcap"), file_of(records));
  const std::string fault = error_of([&] { count_messages(file("g.mcap")); });
  EXPECT_NE(fault.find("a chunk holds only Schema, Channel and Message records"), std::string::npos)
      << fault;
}

}  // namespace
}  // namespace tidal::log
