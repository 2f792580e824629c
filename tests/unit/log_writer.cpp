#include "log/writer.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <memory>

#include "log/check.hpp"
#include "log/error.hpp"
#include "log/reader.hpp"
#include "log/stream.hpp"
#include "msg/cdr.hpp"
#include "msg/motion_field.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/log_files.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::log {
namespace {

using LogWriter = testing::ScratchFolder;
using namespace std::chrono_literals;

std::vector<std::byte> payload(std::size_t size, int seed) {
  std::vector<std::byte> out(size);
  for (std::size_t i = 0; i < size; ++i) out[i] = static_cast<std::byte>(seed * 31 + i * 7);
  return out;
}

template <typename Call>
std::string error_of(Call call) {
  try {
    call();
  } catch (const Error& error) {
    return error.what();
  }
  return "";
}

// Every record of `file` in order, as its kind (an index into log::Record).
std::vector<std::size_t> record_kinds(const std::filesystem::path& file) {
  RecordStream stream(file, {.open_chunks = false});
  std::vector<std::size_t> kinds;
  while (const Record* record = stream.next()) kinds.push_back(record->index());
  return kinds;
}

TEST_F(LogWriter, WritesALogItsReaderReadsBack) {
  std::vector<std::vector<std::byte>> written;
  {
    Writer writer(file("run.mcap"), {.compression = Compression::Lz4, .chunk_bytes = 1000});
    const auto surrogate =
        writer.add_channel("/breathing/surrogate", msg::SurrogateSample::descriptor());
    const auto field = writer.add_channel("/model/field", msg::MotionField::descriptor());
    for (int i = 0; i < 40; ++i) {
      written.push_back(payload(50 + i * 10, i));
      writer.write({i % 4 == 3 ? field : surrogate, static_cast<std::uint32_t>(i),
                    1000 + static_cast<std::uint64_t>(i), 900 + static_cast<std::uint64_t>(i),
                    written.back()});
    }
    writer.attach({2000, 1, "station.toml", "application/toml", payload(30, 1), 0});
    writer.write_metadata({"tidal.recording", {{"missed", "0"}}});
    writer.close();
  }
  const Reader reader(file("run.mcap"));
  EXPECT_TRUE(reader.used_summary());
  EXPECT_EQ(reader.header().profile, "ros2");
  EXPECT_EQ(reader.header().library, tidal_library());
  EXPECT_TRUE(tidal_library().starts_with("tidal 0."))
      << tidal_library();  // the CMake project version
  ASSERT_EQ(reader.channels().size(), 2u);
  ASSERT_EQ(reader.schemas().size(), 2u);
  ASSERT_TRUE(reader.statistics().has_value());
  const Statistics& statistics = *reader.statistics();
  EXPECT_EQ(statistics.message_count, 40u);
  EXPECT_EQ(statistics.channel_count, 2u);
  EXPECT_EQ(statistics.schema_count, 2);
  EXPECT_EQ(statistics.attachment_count, 1u);
  EXPECT_EQ(statistics.metadata_count, 1u);
  EXPECT_EQ(statistics.message_start_time_ns, 1000u);
  EXPECT_EQ(statistics.message_end_time_ns, 1039u);
  EXPECT_EQ(statistics.channel_message_counts,
            (std::map<std::uint16_t, std::uint64_t>{{1, 30}, {2, 10}}));
  EXPECT_EQ(statistics.chunk_count, reader.chunk_indexes().size());
  EXPECT_GT(reader.chunk_indexes().size(), 5u);
  auto cursor = reader.messages();
  for (int i = 0; i < 40; ++i) {
    const auto view = cursor.next();
    ASSERT_TRUE(view.has_value()) << i;
    EXPECT_EQ(view->message.sequence, static_cast<std::uint32_t>(i));
    EXPECT_EQ(view->message.log_time_ns, 1000u + i);
    EXPECT_EQ(view->message.publish_time_ns, 900u + i);
    EXPECT_EQ(view->channel->topic, i % 4 == 3 ? "/model/field" : "/breathing/surrogate");
    EXPECT_TRUE(std::ranges::equal(view->message.data, written[i]));
  }
  EXPECT_FALSE(cursor.next().has_value());
  ASSERT_EQ(reader.attachment_indexes().size(), 1u);
  const Attachment attachment = reader.read_attachment(reader.attachment_indexes()[0]);
  EXPECT_EQ(attachment.name, "station.toml");
  EXPECT_EQ(attachment.data, payload(30, 1));
  ASSERT_EQ(reader.metadata_indexes().size(), 1u);
  EXPECT_EQ(reader.read_metadata(reader.metadata_indexes()[0]).metadata,
            (StringMap{{"missed", "0"}}));
}

TEST_F(LogWriter, ATidalTypeGetsItsRos2SchemaAndACdrChannel) {
  {
    Writer writer(file("types.mcap"));
    writer.add_channel("/model/field", msg::MotionField::descriptor());
    writer.add_channel("/model/field_again", msg::MotionField::descriptor());
    writer.close();
  }
  const Reader reader(file("types.mcap"));
  ASSERT_EQ(reader.schemas().size(), 1u);  // the same type: one schema
  const Schema& schema = reader.schemas().begin()->second;
  EXPECT_EQ(schema.name, "tidal_msgs/msg/MotionField");
  EXPECT_EQ(schema.encoding, "ros2msg");
  const std::string_view text = msg::MotionField::descriptor().schema_text;
  EXPECT_TRUE(std::ranges::equal(schema.data, std::as_bytes(std::span(text.data(), text.size()))));
  // Dependencies follow a line of 80 '=' and "MSG: pkg/Type", as @foxglove/rosmsg reads them.
  EXPECT_NE(text.find(std::string(80, '=') + "\nMSG: tidal_msgs/Header\n"), std::string::npos);
  for (const auto& [id, channel] : reader.channels()) {
    EXPECT_EQ(channel.message_encoding, "cdr");
    EXPECT_EQ(channel.schema_id, schema.id);
    EXPECT_TRUE(channel.metadata.contains("offered_qos_profiles"));
  }
}

TEST_F(LogWriter, ClosesAChunkWhenItHoldsChunkBytes) {
  Writer writer(file("size.mcap"), {.compression = Compression::None, .chunk_bytes = 1000});
  const auto channel = writer.add_channel("/a", 0, "x-raw");
  const auto data = payload(100, 0);  // a record of 9 + 22 + 100 bytes
  const std::uint64_t header_bytes = writer.bytes_written();
  for (int i = 0; i < 7; ++i) writer.write({channel, 0, 1, 1, data});
  EXPECT_EQ(writer.bytes_written(), header_bytes);  // 7 · 131 + the channel: still open
  writer.write({channel, 0, 1, 1, data});
  EXPECT_GT(writer.bytes_written(), header_bytes + 8 * 131);
  writer.close();
  const Reader reader(file("size.mcap"));
  ASSERT_EQ(reader.chunk_indexes().size(), 1u);
  EXPECT_GE(reader.chunk_indexes()[0].uncompressed_size, 1000u);
}

// Large messages handed over with their owner are written from the owner's bytes (not copied)
// into the same file, byte for byte, as copied ones; the owner is kept until its chunk is out.
TEST_F(LogWriter, ABorrowedMessageGivesTheBytesOfACopiedOneAndIsKeptUntilItsChunkIsWritten) {
  const std::vector<std::size_t> sizes = {100, Writer::kBorrowBytes, 30, 300'000, 5, 200'000};
  std::vector<std::weak_ptr<const std::vector<std::byte>>> kept;
  const auto write_log = [&](const std::filesystem::path& path, bool borrow) {
    Writer writer(path, {.compression = Compression::None, .chunk_bytes = 300'000});
    const auto channel = writer.add_channel("/model/field", msg::MotionField::descriptor());
    for (std::size_t i = 0; i < sizes.size(); ++i) {
      auto data = std::make_shared<const std::vector<std::byte>>(payload(sizes[i], int(i)));
      const Message message{channel, std::uint32_t(i), 100 + i, 90 + i, *data};
      if (!borrow) {
        writer.write(message);
        continue;
      }
      kept.push_back(data);
      const std::uint64_t chunks = writer.statistics().chunk_count;
      writer.write(message, std::move(data));
      // Small ones are copied; a large one stays with the writer until its chunk is written.
      EXPECT_EQ(kept.back().expired(),
                sizes[i] < Writer::kBorrowBytes || writer.statistics().chunk_count != chunks)
          << "message " << i;
    }
    writer.close();
  };
  write_log(file("copied.mcap"), false);
  write_log(file("borrowed.mcap"), true);
  for (const auto& owner : kept) EXPECT_TRUE(owner.expired());
  EXPECT_EQ(testing::read_log_bytes(file("borrowed.mcap")),
            testing::read_log_bytes(file("copied.mcap")));
  const CheckSummary checked = check(file("borrowed.mcap"));  // every CRC and index
  EXPECT_EQ(checked.messages, sizes.size());
  EXPECT_EQ(checked.chunks, 2u);  // the 4th message filled the first chunk
}

TEST_F(LogWriter, ClosesAChunkOlderThanChunkMaxAge) {
  auto now = std::chrono::steady_clock::time_point{};
  Writer writer(file("age.mcap"), {.chunk_max_age = 1s, .now = [&] { return now; }});
  const auto channel = writer.add_channel("/a", 0, "x-raw");
  const auto data = payload(10, 0);
  writer.write({channel, 0, 1, 1, data});
  const std::uint64_t open_bytes = writer.bytes_written();
  now += 900ms;
  writer.write({channel, 1, 2, 2, data});
  EXPECT_FALSE(writer.close_chunk_if_due());
  EXPECT_EQ(writer.bytes_written(), open_bytes);
  now += 100ms;  // the chunk opened 1 s ago
  EXPECT_TRUE(writer.close_chunk_if_due());
  EXPECT_GT(writer.bytes_written(), open_bytes);
  EXPECT_FALSE(writer.close_chunk_if_due());  // nothing open
  // The closed chunk is on disk before the log is closed: a stream reads both messages,
  // then finds the file unfinished.
  RecordStream stream(file("age.mcap"));
  int messages = 0;
  const std::string fault = error_of([&] {
    while (const Record* record = stream.next())
      messages += std::holds_alternative<Message>(*record);
  });
  EXPECT_EQ(messages, 2);
  EXPECT_NE(fault.find("truncated"), std::string::npos) << fault;
  // A write after the age closes the chunk it opened... at the next write past the age.
  writer.write({channel, 2, 3, 3, data});
  const std::uint64_t reopened = writer.bytes_written();
  now += 2s;
  writer.write({channel, 3, 4, 4, data});
  EXPECT_GT(writer.bytes_written(), reopened);
}

TEST_F(LogWriter, MessageIndexesPointAtTheirMessages) {
  {
    Writer writer(file("index.mcap"), {.compression = Compression::Zstd, .chunk_bytes = 500});
    const auto a = writer.add_channel("/a", 0, "x-raw");
    const auto b = writer.add_channel("/b", 0, "x-raw");
    for (int i = 0; i < 30; ++i)
      writer.write({i % 3 == 0 ? b : a, static_cast<std::uint32_t>(i),
                    100 - static_cast<std::uint64_t>(i), 0, payload(40, i)});
    writer.close();
  }
  // Where each message is, by a stream through the chunks...
  std::map<std::uint64_t, std::map<std::uint16_t, std::vector<MessageIndexEntry>>> found;
  RecordStream stream(file("index.mcap"));
  while (const Record* record = stream.next()) {
    if (const auto* message = std::get_if<Message>(record))
      found[stream.record_offset()][message->channel_id].push_back(
          {message->log_time_ns, *stream.offset_in_chunk()});
  }
  // ... is where the message indexes after each chunk say.
  const Reader reader(file("index.mcap"));
  ASSERT_EQ(reader.chunk_indexes().size(), found.size());
  for (const ChunkIndex& chunk : reader.chunk_indexes()) {
    std::map<std::uint16_t, std::vector<MessageIndexEntry>> indexed;
    for (const MessageIndex& index : reader.read_message_indexes(chunk))
      if (!index.records.empty()) indexed[index.channel_id] = index.records;
    EXPECT_EQ(indexed, found[chunk.chunk_start_offset]);
  }
}

TEST_F(LogWriter, LaysOutTheFileAsTheSpecificationShows) {
  {
    Writer writer(file("layout.mcap"), {.compression = Compression::None});
    const auto channel = writer.add_channel("/a", writer.add_schema("s", "x-text", {}), "x-raw");
    writer.write({channel, 0, 1, 1, payload(4, 0)});
    writer.attach({1, 1, "a", "text/plain", {}, 0});
    writer.close();
  }
  using K = std::size_t;
  const auto kind = [](auto type) { return Record(type).index(); };
  const std::vector<K> expected = {
      kind(Header{}),          kind(Attachment{}),    kind(Chunk{}),         kind(MessageIndex{}),
      kind(DataEnd{}),         kind(Schema{}),        kind(Channel{}),       kind(Statistics{}),
      kind(AttachmentIndex{}), kind(ChunkIndex{}),    kind(SummaryOffset{}), kind(SummaryOffset{}),
      kind(SummaryOffset{}),   kind(SummaryOffset{}), kind(SummaryOffset{}), kind(Footer{})};
  EXPECT_EQ(record_kinds(file("layout.mcap")), expected);
}

TEST_F(LogWriter, WithoutChunksWritesMessagesIntoTheDataSection) {
  {
    Writer writer(file("flat.mcap"), {.chunked = false});
    const auto channel = writer.add_channel("/a", 0, "x-raw");
    for (int i = 0; i < 5; ++i)
      writer.write({channel, static_cast<std::uint32_t>(i), 10 - static_cast<std::uint64_t>(i), 0,
                    payload(8, i)});
    writer.close();
  }
  const Reader reader(file("flat.mcap"));
  EXPECT_TRUE(reader.chunk_indexes().empty());
  EXPECT_FALSE(reader.used_summary());  // unindexed messages: found by a scan
  auto cursor = reader.messages();
  for (int i = 4; i >= 0; --i) {
    const auto view = cursor.next();
    ASSERT_TRUE(view.has_value());
    EXPECT_EQ(view->message.sequence, static_cast<std::uint32_t>(i));  // by log time
  }
  EXPECT_FALSE(cursor.next().has_value());
}

TEST_F(LogWriter, AFailedWriteIsAnError) {
  // /dev/full refuses the magic and the header already.
  EXPECT_EQ(error_of([] { Writer writer("/dev/full"); }),
            "/dev/full: write at byte 0: No space left on device");
}

TEST_F(LogWriter, MisuseIsAnErrorNamingTheCall) {
  Writer writer(file("misuse.mcap"));
  EXPECT_EQ(error_of([&] {
              writer.write({7, 0, 0, 0, {}});
            }),
            path("misuse.mcap") + ": write: no channel has id 7");
  EXPECT_EQ(error_of([&] { writer.add_channel("/a", 3, "cdr"); }),
            path("misuse.mcap") + ": add_channel /a: no schema has id 3");
  writer.close();
  writer.close();  // idempotent
  EXPECT_EQ(error_of([&] { writer.add_schema("a", "b", {}); }),
            path("misuse.mcap") + ": add_schema after close()");
}

TEST_F(LogWriter, TheDestructorFinishesALogNotClosed) {
  {
    Writer writer(file("unclosed.mcap"));
    writer.write({writer.add_channel("/a", 0, "x-raw"), 0, 5, 5, payload(3, 0)});
  }
  const Reader reader(file("unclosed.mcap"));
  EXPECT_TRUE(reader.used_summary());
  EXPECT_EQ(reader.statistics()->message_count, 1u);
}

}  // namespace
}  // namespace tidal::log
