// Rebuilding a complete, indexed MCAP log from a damaged or unfinished one (a recorder that
// was killed, a disk that filled, a flipped bit).
//
//   log::RecoveryReport report = log::recover("cut.mcap", "fixed.mcap");
//   if (report.lost_chunks > 0) std::cout << report.lost_bytes << " bytes lost\n";
//
// Reads the data section record by record and keeps every record that is whole and sound:
// each chunk that decompresses and matches its CRC (with its schemas, channels and
// messages), schemas, channels and messages outside chunks, attachments whose CRC matches,
// metadata. A damaged chunk is dropped; past a record that cannot be framed (a cut, or a
// length or opcode that makes no sense) the reader looks for the next sound chunk. Message
// Index records and the summary are not read: they are rebuilt. The output is written as
// log::Writer writes (one output chunk per kept chunk, message indexes, summary, footer),
// with the input's Header; ids may be renumbered, topics, times, sequences and bytes are kept.
// Throws Error when the input is not an MCAP file (no magic, no Header), when there is
// nothing to recover, or when the output cannot be written (the output is then removed).
// Any thread; touches only its arguments' files.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "log/compression.hpp"

namespace tidal::log {

struct RecoverOptions {
  // The output's chunk compression; the input's first chunk's when not given.
  std::optional<Compression> compression{};
  // A chunk that declares more bytes uncompressed is taken for damage (no allocation of that size).
  std::uint64_t max_chunk_bytes = std::uint64_t{1} << 30;
};

struct RecoveryReport {
  std::uint64_t input_bytes = 0;
  std::uint64_t output_bytes = 0;
  std::uint64_t kept_messages = 0;
  std::uint64_t kept_chunks = 0;
  std::uint64_t kept_attachments = 0;
  std::uint64_t kept_metadata = 0;
  // What was dropped: chunks (whole, damaged, or cut off at the end), the bytes of the data
  // section that were not kept (dropped records, a cut record, bytes skipped to the next
  // sound chunk), and the messages among them that could still be counted.
  std::uint64_t lost_chunks = 0;
  std::uint64_t lost_bytes = 0;
  std::uint64_t lost_messages = 0;
  // True when some lost records held messages that could not be counted (a cut chunk).
  bool lost_messages_uncounted = false;
  // The log times the lost chunks and messages span, as their records say; none if nothing
  // with a time was lost.
  std::optional<std::uint64_t> lost_start_ns{}, lost_end_ns{};
  // The first damage found and where (byte offset), empty for a file that only lacked its
  // summary; whether the data section ended (Data End found).
  std::string first_fault;
  std::uint64_t first_fault_offset = 0;
  bool data_section_complete = false;
};

RecoveryReport recover(const std::filesystem::path& input, const std::filesystem::path& output,
                       RecoverOptions options = {});

}  // namespace tidal::log
