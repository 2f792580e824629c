// Checking an MCAP log against itself, as `mcap doctor` does: every record, every CRC, and
// every index and summary record against the data it describes.
//
//   try {
//     log::CheckSummary ok = log::check("run.mcap");   // fine: what was checked
//   } catch (const log::Error& e) {
//     std::cerr << e.what();                           // "run.mcap: at byte 5218: ..."
//   }
//
// Checked, in file order: the magics, the Header, every record's length and fields, each
// chunk's decompression and CRC, that each chunk's times span its messages, that every
// message's channel and every channel's schema are defined before use, each chunk's Message
// Index records against the messages in it (every channel with messages indexed, each entry
// a message's log time and place), the data section CRC at Data End; then the summary: its
// CRC, its Schema and Channel records against the data's, the Statistics against the counts
// of the data, each Chunk, Attachment and Metadata Index against the record it points at
// (and one for each, if any), and each Summary Offset against the group of records it names.
// The first fault found is thrown as an Error naming the file and the byte offset.
// Reads the file once, holding one chunk at a time. Any thread; touches only its arguments.
#pragma once

#include <cstdint>
#include <filesystem>

namespace tidal::log {

struct CheckSummary {
  std::uint64_t bytes = 0;
  std::uint64_t messages = 0;
  std::uint64_t chunks = 0;
  std::uint64_t message_indexes = 0;
  std::uint64_t summary_records = 0;  // Schema, Channel, Statistics, indexes, offsets
};

struct CheckOptions {
  // A chunk that declares more bytes uncompressed is a fault (no allocation of that size).
  std::uint64_t max_chunk_bytes = std::uint64_t{1} << 30;
};

// Throws Error on the first fault; a file that cannot be read is an Error too.
CheckSummary check(const std::filesystem::path& file, CheckOptions options = {});

}  // namespace tidal::log
