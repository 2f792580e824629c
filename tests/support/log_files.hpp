// MCAP logs for the tests of checking and recovery: a log of several chunks, its bytes, where
// each of its records lies, and the messages each chunk holds.
#pragma once

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <span>
#include <string>
#include <tuple>
#include <vector>

#include "log/records.hpp"
#include "log/stream.hpp"
#include "log/writer.hpp"

namespace tidal::testing {

inline std::vector<std::byte> read_log_bytes(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::vector<char> chars((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto bytes = std::as_bytes(std::span(chars));
  return {bytes.begin(), bytes.end()};
}

inline void write_log_bytes(const std::filesystem::path& file, std::span<const std::byte> bytes) {
  std::ofstream(file, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
}

// A message as the tests compare them: topic, sequence, log time, publish time, bytes.
using LoggedMessage =
    std::tuple<std::string, std::uint32_t, std::uint64_t, std::uint64_t, std::vector<std::byte>>;

// A log of three topics (one without a schema) in chunks of about 2 KiB: `messages` messages
// of 20 to 200 bytes, 1 ms apart, then an attachment and a "tidal.missed" metadata record.
inline void write_test_log(const std::filesystem::path& file, int messages,
                           log::WriterOptions options = {}) {
  if (options.chunk_bytes == log::WriterOptions{}.chunk_bytes) options.chunk_bytes = 2048;
  log::Writer writer(file, std::move(options));
  const auto text = writer.add_schema("test/Text", "x-text", std::as_bytes(std::span("T", 1)));
  const std::uint16_t channels[] = {writer.add_channel("/a", text, "x-raw"),
                                    writer.add_channel("/b", text, "x-raw", {{"k", "v"}}),
                                    writer.add_channel("/c", 0, "x-raw")};
  for (int i = 0; i < messages; ++i) {
    std::vector<std::byte> data(static_cast<std::size_t>(20 + (i * 37) % 180));
    for (std::size_t b = 0; b < data.size(); ++b) data[b] = static_cast<std::byte>(i * 7 + b);
    const std::uint64_t time_ns = 1'700'000'000'000'000'000 + std::uint64_t(i) * 1'000'000;
    writer.write({channels[i % 3], static_cast<std::uint32_t>(i), time_ns, time_ns - 10, data});
  }
  const std::string notes = "[station]\n";
  writer.attach({5, 6, "station.toml", "application/toml",
                 std::vector<std::byte>(std::as_bytes(std::span(notes)).begin(),
                                        std::as_bytes(std::span(notes)).end()),
                 0});
  writer.write_metadata({"tidal.missed", {{"/a", "0"}, {"/b", "3"}}});
  writer.close();
}

// Where a record of the file lies, and for a chunk the messages in it.
struct RecordPlace {
  log::Opcode opcode;
  std::uint64_t offset;
  std::uint64_t length;
  std::vector<LoggedMessage> messages;  // a chunk's
};

// Every record outside chunks of a sound file, in file order.
inline std::vector<RecordPlace> record_places(const std::filesystem::path& file) {
  log::RecordStream stream(file);
  std::vector<RecordPlace> places;
  std::map<std::uint16_t, std::string> topics;
  while (const log::Record* record = stream.next()) {
    if (const auto* channel = std::get_if<log::Channel>(record))
      topics[channel->id] = channel->topic;
    if (!stream.offset_in_chunk()) {
      places.push_back(
          {log::opcode_of(*record), stream.record_offset(), stream.record_length(), {}});
    } else if (const auto* message = std::get_if<log::Message>(record)) {
      places.back().messages.emplace_back(
          topics[message->channel_id], message->sequence, message->log_time_ns,
          message->publish_time_ns,
          std::vector<std::byte>(message->data.begin(), message->data.end()));
    }
  }
  return places;
}

inline std::vector<RecordPlace> chunks_of(const std::vector<RecordPlace>& places) {
  std::vector<RecordPlace> chunks;
  for (const RecordPlace& place : places)
    if (place.opcode == log::Opcode::Chunk) chunks.push_back(place);
  return chunks;
}

}  // namespace tidal::testing
