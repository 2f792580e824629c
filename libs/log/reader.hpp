// Reading an MCAP log through its summary: topics, counts, and messages by time and topic.
//
//   log::Reader log("run.mcap");
//   for (const auto& [id, channel] : log.channels()) std::cout << channel.topic << '\n';
//   auto cursor = log.messages({.start_time_ns = t0, .topics = {"/breathing/surrogate"}});
//   while (auto message = cursor.next()) use(message->channel->topic, message->message.data);
//
// The reader reads the footer and the summary (schemas, channels, chunk, attachment and
// metadata indexes, statistics), then only the chunks a query needs: a chunk outside the
// time range, or without the topics asked for, is never read or decompressed. A file without
// a summary (or with one that lacks what a reader needs) is scanned once, from the start,
// at construction. Messages come in log-time order, file order among equal times.
// Checked: both magics, the footer, the summary CRC, every chunk's CRC when it is read, every
// attachment's CRC; with a scan also the data section's CRC. Unknown records are skipped.
// Errors: the constructor, next(), read_attachment(), read_metadata() and
// read_message_indexes() throw Error naming the file, the byte offset and the fault
// (truncated, wrong magic, a CRC mismatch, a length past the end, a directory, ...).
// A Reader may be used by several threads once constructed; a MessageCursor belongs to one.
// Cursors refer to their Reader: it must outlive them.
#pragma once

#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <queue>
#include <string>
#include <vector>

#include "log/compression.hpp"
#include "log/file.hpp"
#include "log/records.hpp"

namespace tidal::log {

struct ReaderOptions {
  // A chunk that declares more bytes uncompressed is refused (no allocation of that size).
  std::uint64_t max_chunk_bytes = std::uint64_t{1} << 30;
};

struct MessageFilter {
  std::uint64_t start_time_ns = 0;                                        // log times from here ...
  std::uint64_t end_time_ns = std::numeric_limits<std::uint64_t>::max();  // ... to here, inclusive
  std::vector<std::string> topics{};                                      // empty: every topic
};

struct MessageView {
  const Channel* channel = nullptr;
  const Schema* schema = nullptr;  // nullptr for a channel without schema
  Message message;                 // its data is valid until the cursor's next call
};

class Reader;

class MessageCursor {
 public:
  // The next message, or nullopt after the last one.
  std::optional<MessageView> next();

 private:
  friend class Reader;
  // What the cursor has yet to give, in order: chunks it has not read, keyed by their start
  // time, and the messages of chunks it has read (or outside chunks), keyed by log time.
  struct Pending {
    std::uint64_t log_time_ns;
    std::uint64_t file_offset;   // of the chunk, or of a message outside chunks
    std::uint64_t chunk_offset;  // 0 for a chunk itself; 1 + the message's offset in it
    std::size_t what;            // chunk number, or loose-message number
    bool is_chunk;
    std::shared_ptr<const std::vector<std::byte>> records;  // the chunk's records, read
    Message message;  // a chunk's message (its data in `records`)
    bool operator>(const Pending& other) const;
  };
  MessageCursor(const Reader& reader, MessageFilter filter);
  bool wanted(std::uint16_t channel_id) const;
  void read_chunk(std::size_t chunk);
  MessageView view(const Message& message) const;

  const Reader* reader_;
  MessageFilter filter_;
  std::vector<bool> wanted_channels_;  // by channel id; empty: all
  std::priority_queue<Pending, std::vector<Pending>, std::greater<>> pending_;
  Decompressor decompressor_;
  std::shared_ptr<const std::vector<std::byte>> current_;  // keeps the last view's data
  std::vector<std::byte> loose_;                           // the last message outside chunks
};

class Reader {
 public:
  explicit Reader(std::filesystem::path file, ReaderOptions options = {});

  const std::filesystem::path& file() const { return input_.path(); }
  const Header& header() const { return header_; }
  const Footer& footer() const { return footer_; }
  const std::map<std::uint16_t, Schema>& schemas() const { return schemas_; }
  const std::map<std::uint16_t, Channel>& channels() const { return channels_; }
  // The file's Statistics record; counted by the scan where the file has none; nullopt for
  // a file read through a summary without one.
  const std::optional<Statistics>& statistics() const { return statistics_; }
  // Every chunk: from the summary, or found by the scan (with the Message Index records
  // found after each).
  const std::vector<ChunkIndex>& chunk_indexes() const { return chunks_; }
  const std::vector<AttachmentIndex>& attachment_indexes() const { return attachments_; }
  const std::vector<MetadataIndex>& metadata_indexes() const { return metadata_; }
  // True when the summary was enough; false when the data section was scanned.
  bool used_summary() const { return used_summary_; }

  MessageCursor messages(MessageFilter filter = {}) const;
  // The record an index points at, its CRC checked.
  Attachment read_attachment(const AttachmentIndex& index) const;
  Metadata read_metadata(const MetadataIndex& index) const;
  // The Message Index records after a chunk, by channel.
  std::vector<MessageIndex> read_message_indexes(const ChunkIndex& chunk) const;

 private:
  friend class MessageCursor;
  // A message outside chunks, found by the scan.
  struct LooseMessage {
    std::uint64_t offset;  // of the record
    std::uint64_t length;  // of the record
    std::uint64_t log_time_ns;
    std::uint16_t channel_id;
  };
  void read_header();
  bool read_footer_and_summary();
  void read_summary(std::span<const std::byte> summary, std::uint64_t summary_start);
  bool summary_is_enough() const;
  void scan();
  // The record at [offset, offset + length) of `opcode`, its content in `out`.
  void read_record(std::uint64_t offset, std::uint64_t length, Opcode opcode,
                   std::vector<std::byte>& out) const;
  [[noreturn]] void fail(std::uint64_t offset, const std::string& fault) const;

  ReaderOptions options_;
  InputFile input_;
  std::uint64_t data_start_ = 0;  // after the header
  Header header_;
  Footer footer_;
  std::map<std::uint16_t, Schema> schemas_;
  std::map<std::uint16_t, Channel> channels_;
  std::optional<Statistics> statistics_;
  std::vector<ChunkIndex> chunks_;
  // Per chunk, the channels of its messages where known (from its message indexes, or the
  // scan): a cursor skips chunks without a channel it wants.
  std::vector<std::optional<std::vector<std::uint16_t>>> chunk_channels_;
  std::vector<AttachmentIndex> attachments_;
  std::vector<MetadataIndex> metadata_;
  std::vector<LooseMessage> loose_messages_;
  bool used_summary_ = false;
};

}  // namespace tidal::log
