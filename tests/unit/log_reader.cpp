#include "log/reader.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>

#include "log/error.hpp"
#include "log/stream.hpp"
#include "log/writer.hpp"
#include "support/log_files.hpp"
#include "support/message_filler.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::log {
namespace {

using LogReader = testing::ScratchFolder;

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

std::vector<std::byte> payload(std::size_t size, std::uint32_t seed) {
  std::vector<std::byte> out(size);
  for (std::size_t i = 0; i < size; ++i) out[i] = static_cast<std::byte>(seed * 13 + i);
  return out;
}

// (topic, sequence) of every message the cursor gives.
std::vector<std::pair<std::string, std::uint32_t>> read_all(MessageCursor cursor) {
  std::vector<std::pair<std::string, std::uint32_t>> out;
  while (auto view = cursor.next()) out.emplace_back(view->channel->topic, view->message.sequence);
  return out;
}

struct Written {
  std::string topic;
  std::uint32_t sequence;
  std::uint64_t log_time_ns;
};

// A log of two topics in chunks of about `chunk_bytes`; returns what it wrote.
std::vector<Written> write_log(const std::filesystem::path& file, WriterOptions options,
                               const std::vector<std::uint64_t>& times_ns) {
  Writer writer(file, std::move(options));
  const auto a = writer.add_channel("/a", writer.add_schema("A", "x-text", {}), "x-raw");
  const auto b = writer.add_channel("/b", 0, "x-raw");
  std::vector<Written> written;
  for (std::uint32_t i = 0; i < times_ns.size(); ++i) {
    const bool on_b = i % 3 == 2;
    writer.write({on_b ? b : a, i, times_ns[i], times_ns[i], payload(60, i)});
    written.push_back({on_b ? "/b" : "/a", i, times_ns[i]});
  }
  writer.attach({7, 8, "notes.txt", "text/plain", payload(12, 1), 0});
  writer.write_metadata({"run", {{"k", "v"}}});
  writer.close();
  return written;
}

// What a cursor must give: the messages in [start, end] of `topics`, by log time then file
// order.
std::vector<std::pair<std::string, std::uint32_t>> expected(std::vector<Written> written,
                                                            const MessageFilter& filter) {
  std::stable_sort(written.begin(), written.end(), [](const Written& x, const Written& y) {
    return x.log_time_ns < y.log_time_ns;
  });
  std::vector<std::pair<std::string, std::uint32_t>> out;
  for (const Written& w : written) {
    if (w.log_time_ns < filter.start_time_ns || w.log_time_ns > filter.end_time_ns) continue;
    if (!filter.topics.empty() && std::ranges::find(filter.topics, w.topic) == filter.topics.end())
      continue;
    out.emplace_back(w.topic, w.sequence);
  }
  return out;
}

std::vector<std::uint64_t> shuffled_times(std::size_t count) {
  std::vector<std::uint64_t> times;
  testing::Random random(5);
  for (std::size_t i = 0; i < count; ++i) times.push_back(1000 + i * 10 + random.below(40));
  times[count / 2] = times[count / 2 + 1];  // a tie: file order decides
  return times;
}

TEST_F(LogReader, GivesMessagesInLogTimeOrderAcrossOverlappingChunks) {
  const auto written = write_log(file("order.mcap"), {.chunk_bytes = 300}, shuffled_times(60));
  const Reader reader(file("order.mcap"));
  ASSERT_GT(reader.chunk_indexes().size(), 10u);
  EXPECT_EQ(read_all(reader.messages()), expected(written, {}));
}

TEST_F(LogReader, FiltersByTimeAndTopic) {
  const auto written = write_log(file("filter.mcap"), {.chunk_bytes = 300}, shuffled_times(60));
  const Reader reader(file("filter.mcap"));
  for (const MessageFilter& filter :
       {MessageFilter{.start_time_ns = 1200}, MessageFilter{.end_time_ns = 1300},
        MessageFilter{.start_time_ns = 1250, .end_time_ns = 1400}, MessageFilter{.topics = {"/b"}},
        MessageFilter{.start_time_ns = 1300, .topics = {"/a"}},
        MessageFilter{.topics = {"/nothing"}}, MessageFilter{.start_time_ns = 99999}}) {
    EXPECT_EQ(read_all(reader.messages(filter)), expected(written, filter))
        << filter.start_time_ns << ".." << filter.end_time_ns;
  }
}

// Damages the compressed records of the chunks that `damage` picks, so reading them fails.
void damage_chunks(const std::filesystem::path& file, const Reader& reader,
                   const std::function<bool(const ChunkIndex&)>& damage) {
  auto bytes = read_log_bytes(file);
  for (const ChunkIndex& chunk : reader.chunk_indexes()) {
    if (damage(chunk)) bytes[chunk.chunk_start_offset + chunk.chunk_length - 3] ^= std::byte{0x5a};
  }
  write_log_bytes(file, bytes);
}

TEST_F(LogReader, ReadsOnlyTheChunksInTheTimeRange) {
  std::vector<std::uint64_t> times;
  for (std::uint64_t t = 0; t < 60; ++t) times.push_back(1000 + t * 10);
  const auto written = write_log(file("seek.mcap"), {.chunk_bytes = 300}, times);
  damage_chunks(file("seek.mcap"), Reader(file("seek.mcap")),
                [](const ChunkIndex& chunk) { return chunk.message_end_time_ns < 1300; });
  const Reader reader(file("seek.mcap"));
  const MessageFilter later{.start_time_ns = 1300};
  EXPECT_EQ(read_all(reader.messages(later)), expected(written, later));
  // The damaged chunks are there: reading them fails, naming the fault.
  const std::string fault = error_of([&] { read_all(reader.messages()); });
  EXPECT_NE(fault.find(path("seek.mcap") + ": at byte "), std::string::npos) << fault;
}

TEST_F(LogReader, ReadsOnlyTheChunksWithTheTopicsAskedFor) {
  // /b's messages in chunks of their own: every 10th message, with chunks closed around it.
  std::vector<Written> written;
  {
    Writer writer(file("topics.mcap"), {.compression = Compression::Lz4});
    const auto a = writer.add_channel("/a", 0, "x-raw");
    const auto b = writer.add_channel("/b", 0, "x-raw");
    writer.close_chunk();
    for (std::uint32_t i = 0; i < 50; ++i) {
      const bool on_b = i % 10 == 0;
      writer.write({on_b ? b : a, i, 100 + i, 100 + i, payload(30, i)});
      written.push_back({on_b ? "/b" : "/a", i, 100 + i});
      if (on_b || i % 10 == 9) writer.close_chunk();
    }
    writer.close();
  }
  const Reader original(file("topics.mcap"));
  damage_chunks(file("topics.mcap"), original, [](const ChunkIndex& chunk) {
    return !chunk.message_index_offsets.contains(2);  // every chunk without /b
  });
  const Reader reader(file("topics.mcap"));
  const MessageFilter only_b{.topics = {"/b"}};
  EXPECT_EQ(read_all(reader.messages(only_b)), expected(written, only_b));
  EXPECT_NE(error_of([&] { read_all(reader.messages({.topics = {"/a"}})); }), "");
}

TEST_F(LogReader, ScansAFileWithoutASummary) {
  const auto times = shuffled_times(40);
  WriterOptions bare{.chunk_bytes = 400,
                     .message_indexes = false,
                     .chunk_indexes = false,
                     .attachment_indexes = false,
                     .metadata_indexes = false,
                     .statistics = false,
                     .repeated_schemas = false,
                     .repeated_channels = false,
                     .summary_offsets = false};
  const auto written = write_log(file("bare.mcap"), bare, times);
  const Reader reader(file("bare.mcap"));
  EXPECT_FALSE(reader.used_summary());
  EXPECT_EQ(reader.footer().summary_start, 0u);
  EXPECT_EQ(reader.channels().size(), 2u);
  EXPECT_EQ(reader.schemas().size(), 1u);
  EXPECT_GT(reader.chunk_indexes().size(), 3u);
  ASSERT_TRUE(reader.statistics().has_value());  // counted by the scan
  EXPECT_EQ(reader.statistics()->message_count, 40u);
  EXPECT_EQ(reader.statistics()->chunk_count, reader.chunk_indexes().size());
  EXPECT_EQ(read_all(reader.messages()), expected(written, {}));
  const MessageFilter filter{.start_time_ns = 1100, .topics = {"/a"}};
  EXPECT_EQ(read_all(reader.messages(filter)), expected(written, filter));
  ASSERT_EQ(reader.attachment_indexes().size(), 1u);
  EXPECT_EQ(reader.read_attachment(reader.attachment_indexes()[0]).name, "notes.txt");
  ASSERT_EQ(reader.metadata_indexes().size(), 1u);
  EXPECT_EQ(reader.read_metadata(reader.metadata_indexes()[0]).name, "run");
}

TEST_F(LogReader, TheScanChecksTheDataSectionCrc) {
  write_log(file("crc.mcap"), {.chunked = false, .statistics = false}, {1, 2, 3});
  auto bytes = read_log_bytes(file("crc.mcap"));
  const auto message = payload(60, 1);
  const auto at = std::ranges::search(bytes, message).begin();
  *(at + 30) ^= std::byte{1};
  write_log_bytes(file("crc.mcap"), bytes);
  const std::string fault = error_of([&] { Reader reader(file("crc.mcap")); });
  EXPECT_NE(fault.find("data section CRC mismatch"), std::string::npos) << fault;
}

TEST_F(LogReader, BadFilesAreErrorsNamingTheFileAndTheFault) {
  const std::string name = path("bad.mcap");
  const auto read = [&](std::span<const std::byte> bytes) {
    write_log_bytes(file("bad.mcap"), bytes);
    return error_of([&] { Reader reader(file("bad.mcap")); });
  };
  EXPECT_EQ(read({}), name + ": at byte 0: empty file (0 bytes), not an MCAP log");
  const std::string text = "%PDF-1.4 not a log at all";
  EXPECT_EQ(read(std::as_bytes(std::span(text))),
            name + ": at byte 0: not an MCAP file: it does not start with the MCAP magic");
  EXPECT_EQ(error_of([&] { Reader reader(folder_); }),
            folder_.string() + ": is a directory, not an MCAP file");
  EXPECT_EQ(error_of([&] { Reader reader(file("missing.mcap")); }),
            path("missing.mcap") + ": cannot open the file: No such file or directory");
  // Every truncation of a valid log.
  write_log(file("good.mcap"), {.chunk_bytes = 300}, shuffled_times(10));
  const auto good = read_log_bytes(file("good.mcap"));
  for (std::size_t size = 1; size < good.size(); ++size) {
    const std::string fault = read(std::span(good).first(size));
    ASSERT_EQ(fault.rfind(name + ": at byte ", 0), 0u) << size << ": " << fault;
  }
  EXPECT_EQ(read(std::span(good).first(good.size() - 1)),
            name + ": at byte " + std::to_string(good.size() - 9) +
                ": truncated or unfinished: the file does not end with the MCAP magic (was the "
                "writer stopped before it closed the log?)");
}

// Bounded fuzzing: seeded flips and truncations of a valid log must give a log::Error or a
// valid read, never a crash, a hang or another exception. The stream reader, which checks
// every CRC, must refuse every one of them.
TEST_F(LogReader, ReportsEveryCorruptionAsAnError) {
  {
    Writer writer(file("valid.mcap"), {.chunk_bytes = 700});
    const auto a =
        writer.add_channel("/a", writer.add_schema("A", "x-text", payload(9, 3)), "x-raw");
    const auto b = writer.add_channel("/b", 0, "x-raw", {{"k", "v"}});
    for (std::uint32_t i = 0; i < 30; ++i) {
      if (i == 10) writer.attach({5, 6, "a.bin", "application/octet-stream", payload(40, 2), 0});
      writer.write({i % 2 == 0 ? a : b, i, 1000 + (i * 7919) % 300, i, payload(20 + i, i)});
    }
    writer.write_metadata({"m", {{"x", "y"}}});
    writer.close();
  }
  const auto valid = read_log_bytes(file("valid.mcap"));
  const auto read_everything = [&](const std::filesystem::path& path) {
    const Reader reader(path, {.max_chunk_bytes = 1 << 20});
    std::size_t messages = 0;
    auto cursor = reader.messages();
    while (cursor.next()) ++messages;
    for (const auto& index : reader.attachment_indexes()) reader.read_attachment(index);
    for (const auto& index : reader.metadata_indexes()) reader.read_metadata(index);
    for (const auto& chunk : reader.chunk_indexes()) reader.read_message_indexes(chunk);
    return messages;
  };
  const auto stream_everything = [&](const std::filesystem::path& path) {
    RecordStream stream(path, {.max_chunk_bytes = 1 << 20});
    while (stream.next()) {
    }
  };
  ASSERT_EQ(read_everything(file("valid.mcap")), 30u);

  testing::Random random(2024);
  int reader_errors = 0;
  constexpr int kFlips = 1500;
  constexpr int kCuts = 150;
  for (int trial = 0; trial < kFlips + kCuts; ++trial) {
    auto bytes = valid;
    if (trial < kFlips) {
      bytes[random.below(static_cast<std::uint32_t>(bytes.size()))] ^=
          static_cast<std::byte>(1 + random.below(255));
    } else {
      bytes.resize(random.below(static_cast<std::uint32_t>(bytes.size())));
    }
    write_log_bytes(file("fuzzed.mcap"), bytes);
    try {
      read_everything(file("fuzzed.mcap"));
    } catch (const Error& error) {
      ++reader_errors;
      EXPECT_EQ(std::string(error.what()).rfind(path("fuzzed.mcap") + ": ", 0), 0u) << error.what();
    } catch (const std::exception& error) {
      ADD_FAILURE() << "trial " << trial << ": not a log::Error: " << error.what();
    }
    EXPECT_NE(error_of([&] { stream_everything(file("fuzzed.mcap")); }), "")
        << "trial " << trial << ": the stream reader took a damaged file";
  }
  // Most damage is found by the indexed reader too (the rest is in bytes it does not need).
  EXPECT_GT(reader_errors, (kFlips + kCuts) * 7 / 10);
}

}  // namespace
}  // namespace tidal::log
