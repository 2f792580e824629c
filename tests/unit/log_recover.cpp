#include "log/recover.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <string>

#include "log/check.hpp"
#include "log/error.hpp"
#include "log/reader.hpp"
#include "support/log_files.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::log {
namespace {

using LogRecover = testing::ScratchFolder;
using testing::chunks_of;
using testing::LoggedMessage;
using testing::read_log_bytes;
using testing::record_places;
using testing::RecordPlace;
using testing::write_log_bytes;
using testing::write_test_log;

std::vector<LoggedMessage> messages_in(const std::filesystem::path& file) {
  const Reader reader(file);
  std::vector<LoggedMessage> out;
  auto cursor = reader.messages();
  while (auto view = cursor.next()) {
    const Message& m = view->message;
    out.emplace_back(view->channel->topic, m.sequence, m.log_time_ns, m.publish_time_ns,
                     std::vector<std::byte>(m.data.begin(), m.data.end()));
  }
  return out;
}

// The messages of the chunks that end at or before `cut`.
std::vector<LoggedMessage> messages_before(const std::vector<RecordPlace>& chunks,
                                           std::uint64_t cut) {
  std::vector<LoggedMessage> out;
  for (const RecordPlace& chunk : chunks)
    if (chunk.offset + chunk.length <= cut)
      out.insert(out.end(), chunk.messages.begin(), chunk.messages.end());
  return out;
}

// Recovers `input` and checks the result: it passes check(), holds exactly `expected`.
RecoveryReport recover_and_check(const std::filesystem::path& input,
                                 const std::filesystem::path& output,
                                 const std::vector<LoggedMessage>& expected) {
  const RecoveryReport report = recover(input, output);
  EXPECT_NO_THROW(check(output)) << input;
  EXPECT_EQ(report.kept_messages, expected.size());
  EXPECT_TRUE(messages_in(output) == expected) << input;
  EXPECT_EQ(report.output_bytes, std::filesystem::file_size(output));
  return report;
}

TEST_F(LogRecover, KeepsAllOfASoundLog) {
  write_test_log(file("log.mcap"), 300);
  const auto places = record_places(file("log.mcap"));
  const RecoveryReport report =
      recover_and_check(file("log.mcap"), file("out.mcap"), messages_before(chunks_of(places), -1));
  EXPECT_EQ(report.lost_bytes, 0u);
  EXPECT_EQ(report.lost_chunks, 0u);
  EXPECT_TRUE(report.data_section_complete);
  EXPECT_TRUE(report.first_fault.empty());
  EXPECT_EQ(report.kept_chunks, chunks_of(places).size());
  const Reader reader(file("out.mcap"));
  ASSERT_EQ(reader.attachment_indexes().size(), 1u);
  EXPECT_EQ(reader.read_attachment(reader.attachment_indexes()[0]).name, "station.toml");
  ASSERT_EQ(reader.metadata_indexes().size(), 1u);
  EXPECT_EQ(reader.read_metadata(reader.metadata_indexes()[0]).metadata.at("/b"), "3");
  EXPECT_EQ(reader.header().library, tidal_library());
  EXPECT_EQ(reader.channels().at(2).metadata.at("k"), "v");
  EXPECT_EQ(reader.channels().at(3).schema_id, 0);
}

TEST_F(LogRecover, KeepsExactlyTheWholeChunksOfALogCutAtEachRecord) {
  write_test_log(file("log.mcap"), 300, {.compression = Compression::Lz4});
  const auto places = record_places(file("log.mcap"));
  const auto chunks = chunks_of(places);
  const auto bytes = read_log_bytes(file("log.mcap"));
  for (const RecordPlace& place : places) {
    for (std::uint64_t cut : {place.offset, place.offset + 1, place.offset + place.length - 1}) {
      SCOPED_TRACE("cut at " + std::to_string(cut));
      write_log_bytes(file("cut.mcap"), std::span(bytes).first(cut));
      const std::vector<LoggedMessage> expected = messages_before(chunks, cut);
      if (cut < places[0].offset + places[0].length) {  // no whole Header
        EXPECT_THROW(recover(file("cut.mcap"), file("out.mcap")), Error);
        continue;
      }
      const RecoveryReport report = recover_and_check(file("cut.mcap"), file("out.mcap"), expected);
      const bool in_chunk = place.opcode == Opcode::Chunk && cut > place.offset;
      EXPECT_EQ(report.lost_chunks, in_chunk ? 1u : 0u);
      if (in_chunk && cut >= place.offset + 9 + 16) {  // its times were there to read
        ASSERT_TRUE(report.lost_start_ns);
        EXPECT_EQ(*report.lost_start_ns, std::get<2>(place.messages.front()));
        EXPECT_EQ(*report.lost_end_ns, std::get<2>(place.messages.back()));
      }
    }
  }
}

TEST_F(LogRecover, KeepsExactlyTheWholeChunksOfALogCutAnywhere) {
  write_test_log(file("log.mcap"), 300);
  const auto chunks = chunks_of(record_places(file("log.mcap")));
  const auto bytes = read_log_bytes(file("log.mcap"));
  std::mt19937_64 random(7);
  for (int i = 0; i < 200; ++i) {
    const std::uint64_t cut = 40 + random() % (bytes.size() - 40);
    SCOPED_TRACE("cut at " + std::to_string(cut));
    write_log_bytes(file("cut.mcap"), std::span(bytes).first(cut));
    const RecoveryReport report =
        recover_and_check(file("cut.mcap"), file("out.mcap"), messages_before(chunks, cut));
    EXPECT_EQ(report.input_bytes, cut);
    if (report.lost_bytes > 0) {
      EXPECT_FALSE(report.first_fault.empty());
    }
  }
}

TEST_F(LogRecover, DropsADamagedChunkAndKeepsTheOthers) {
  write_test_log(file("log.mcap"), 300);
  auto chunks = chunks_of(record_places(file("log.mcap")));
  auto bytes = read_log_bytes(file("log.mcap"));
  const RecordPlace damaged = chunks[3];
  bytes[damaged.offset + damaged.length - 20] ^= std::byte{4};
  write_log_bytes(file("bad.mcap"), bytes);
  chunks.erase(chunks.begin() + 3);
  const RecoveryReport report =
      recover_and_check(file("bad.mcap"), file("out.mcap"), messages_before(chunks, -1));
  EXPECT_EQ(report.lost_chunks, 1u);
  EXPECT_EQ(report.lost_bytes, damaged.length);
  EXPECT_EQ(report.first_fault_offset, damaged.offset);
  EXPECT_TRUE(report.lost_messages_uncounted);
  EXPECT_EQ(*report.lost_start_ns, std::get<2>(damaged.messages.front()));
  EXPECT_EQ(*report.lost_end_ns, std::get<2>(damaged.messages.back()));
  EXPECT_TRUE(report.data_section_complete);
}

TEST_F(LogRecover, FindsTheNextChunkPastADamagedLength) {
  write_test_log(file("log.mcap"), 300);
  const auto places = record_places(file("log.mcap"));
  for (std::uint64_t length : {std::uint64_t{0xffff'ffff'ffff}, std::uint64_t{30}}) {
    auto chunks = chunks_of(places);
    auto bytes = read_log_bytes(file("log.mcap"));
    const std::uint64_t damaged_at = chunks[2].offset;
    std::memcpy(bytes.data() + damaged_at + 1, &length, sizeof length);
    write_log_bytes(file("bad.mcap"), bytes);
    chunks.erase(chunks.begin() + 2);
    const RecoveryReport report =
        recover_and_check(file("bad.mcap"), file("out.mcap"), messages_before(chunks, -1));
    EXPECT_EQ(report.lost_chunks, 1u);
    EXPECT_EQ(report.first_fault_offset, damaged_at);
    EXPECT_EQ(report.lost_bytes, chunks[2].offset - damaged_at);  // up to the next chunk
  }
}

TEST_F(LogRecover, RefusesWhatIsNotAnMcapLogAndLeavesNoOutput) {
  write_log_bytes(file("empty.mcap"), {});
  const std::string text = "not a log at all, but long enough to have a header";
  write_log_bytes(file("text.mcap"), std::as_bytes(std::span(text)));
  for (const std::filesystem::path& input :
       {file("empty.mcap"), file("text.mcap"), file("none.mcap"), folder_}) {
    try {
      recover(input, file("out.mcap"));
      ADD_FAILURE() << input << " was recovered";
    } catch (const Error& error) {
      EXPECT_TRUE(std::string(error.what()).starts_with(input.string() + ": ")) << error.what();
    }
    EXPECT_FALSE(std::filesystem::exists(file("out.mcap")));
  }
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(folder_), {}), 2);
}

TEST_F(LogRecover, RefusesToWriteOverItsInputOrWhereItCannot) {
  write_test_log(file("log.mcap"), 30);
  const auto before = read_log_bytes(file("log.mcap"));
  EXPECT_THROW(recover(file("log.mcap"), file("log.mcap")), Error);
  EXPECT_THROW(recover(file("log.mcap"), folder_ / "." / "log.mcap"), Error);
  EXPECT_EQ(read_log_bytes(file("log.mcap")), before);
  EXPECT_THROW(recover(file("log.mcap"), file("missing/out.mcap")), Error);
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(folder_), {}), 1);
}

}  // namespace
}  // namespace tidal::log
