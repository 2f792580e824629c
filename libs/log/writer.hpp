// Writing an MCAP log: schemas and channels once, then messages, which go into chunks.
//
//   log::Writer log("run.mcap");                          // zstd chunks, full summary
//   auto channel = log.add_channel("/breathing/surrogate", msg::SurrogateSample::descriptor());
//   log.write({.channel_id = channel, .sequence = seq, .log_time_ns = now_ns,
//              .publish_time_ns = stamp_ns, .data = cdr_bytes});
//   log.close();                                          // summary, footer: the file is done
//
// The file is valid MCAP only once close() returns; until then it is a data section that a
// reader can rebuild: every closed chunk is complete on disk. A chunk closes when it holds
// chunk_bytes, when it is older than chunk_max_age at the next write() or
// close_chunk_if_due(), or at close_chunk() and close().
// A Writer belongs to one thread. Every function may throw Error: a failed write names the
// file and what the system said; a message on an unknown channel, or a call after close(),
// is an Error too. After an Error the file is incomplete and further calls throw again.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "log/compression.hpp"
#include "log/file.hpp"
#include "log/records.hpp"
#include "msg/descriptor.hpp"

namespace tidal::log {

// "tidal <version>": what a Tidal log's Header names as its writer.
std::string tidal_library();

struct WriterOptions {
  std::string profile = "ros2";
  std::string library = tidal_library();
  Compression compression = Compression::Zstd;
  int zstd_level = 1;  // 1 fastest .. 19 smallest
  // Messages go into chunks; false writes them straight into the data section (unindexed).
  bool chunked = true;
  // A chunk closes once its records reach this many bytes (before compression).
  std::size_t chunk_bytes = 4 * 1024 * 1024;
  // ... or once it has been open this long, so a killed writer loses at most this much.
  std::chrono::nanoseconds chunk_max_age = std::chrono::seconds(1);
  // close() flushes the file to the storage device (fdatasync) before it returns.
  bool sync_on_close = false;
  // The clock chunk_max_age is measured on (tests give their own).
  std::function<std::chrono::steady_clock::time_point()> now = std::chrono::steady_clock::now;

  // What the file indexes and summarises; all on for Tidal's logs. The conformance tests
  // turn them off one by one, as the MCAP specification's test variants do.
  bool message_indexes = true;
  bool chunk_indexes = true;
  bool attachment_indexes = true;
  bool metadata_indexes = true;
  bool statistics = true;
  bool repeated_schemas = true;   // the summary repeats every Schema record
  bool repeated_channels = true;  // ... and every Channel record
  bool summary_offsets = true;
  // Bytes appended to every record outside chunks whose format may grow, as a later
  // version's fields would be: only for testing readers (the specification's "pad" variants).
  std::vector<std::byte> record_padding{};
};

class Writer {
 public:
  // Creates (or truncates) `file` and writes the magic and the header.
  explicit Writer(std::filesystem::path file, WriterOptions options = {});
  // Finishes the file as close() does if close() was not called, ignoring errors (nobody
  // is left to hear them): call close() to know that the log is complete.
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Adds a schema and returns its id (1, 2, ...); the same name, encoding and data again
  // return the first id.
  std::uint16_t add_schema(std::string_view name, std::string_view encoding,
                           std::span<const std::byte> data);
  // A Tidal message type: its ROS 2 name, encoding ros2msg, its .msg text with dependencies.
  std::uint16_t add_schema(const msg::Descriptor& type);
  // Adds a channel and returns its id (1, 2, ...). schema_id 0: no schema.
  std::uint16_t add_channel(std::string_view topic, std::uint16_t schema_id,
                            std::string_view message_encoding, StringMap metadata = {});
  // A topic of a Tidal message type: its schema (added once), message encoding cdr, and the
  // ros2 profile's offered_qos_profiles metadata.
  std::uint16_t add_channel(std::string_view topic, const msg::Descriptor& type);

  // Writes a message on a channel added before; message.data is copied.
  void write(const Message& message);
  // The same, but a large message (kBorrowBytes of data or more) in an uncompressed chunk is
  // not copied: the writer keeps `owner`, which keeps message.data valid and unchanged, until
  // the chunk is in the file, and writes the data from there. Other messages are copied.
  void write(const Message& message, std::shared_ptr<const void> owner);
  static constexpr std::size_t kBorrowBytes = 64 * 1024;
  // An attachment (a file that explains the log, e.g. the launch file) after the data so far.
  void attach(const Attachment& attachment);
  void write_metadata(const Metadata& metadata);

  // Writes the open chunk (if any) now.
  void close_chunk();
  // Writes the open chunk if it is older than chunk_max_age; true when it did.
  bool close_chunk_if_due();
  // Writes the open chunk, the summary and the footer: the file is complete. Idempotent.
  void close();

  const std::filesystem::path& file() const { return out_.path(); }
  // Bytes in the file so far (a chunk still open is not counted).
  std::uint64_t bytes_written() const { return out_.position(); }
  const Statistics& statistics() const { return statistics_; }

 private:
  void check_open(const char* call) const;
  void write_data(std::span<const std::byte> first, std::span<const std::byte> second = {});
  // Writes `parts` and takes `crc_after` as the data section's CRC with them.
  void write_parts(std::span<const std::span<const std::byte>> parts, std::uint32_t crc_after);
  void add_to_chunk(const Message& message, std::shared_ptr<const void> owner);
  template <typename Record>
  void append_to_chunk(const Record& record);                // copied into chunk_
  void count_chunk_bytes(std::span<const std::byte> bytes);  // the open chunk's size and CRC
  void write_chunk();
  void write_summary_and_footer();

  WriterOptions options_;
  OutputFile out_;
  Compressor compressor_;
  std::uint32_t data_crc_ = 0;  // of every byte written until Data End
  bool closed_ = false;
  bool failed_ = false;

  std::vector<Schema> schemas_;
  std::vector<Channel> channels_;
  std::map<std::uint16_t, std::size_t> channel_by_id_;
  Statistics statistics_;
  std::vector<ChunkIndex> chunk_indexes_;
  std::vector<AttachmentIndex> attachment_indexes_;
  std::vector<MetadataIndex> metadata_indexes_;

  // The open chunk: its records uncompressed, its times, and a message index per channel
  // in the order the channels appeared in it. Its records are the bytes of chunk_ with the
  // borrowed messages' data inserted, each `after` that many bytes of chunk_.
  struct Borrowed {
    std::size_t after = 0;
    std::span<const std::byte> data;
    std::shared_ptr<const void> owner;
  };
  std::vector<std::byte> chunk_;
  std::vector<Borrowed> chunk_borrowed_;
  std::uint64_t chunk_size_ = 0;  // of the records, borrowed data included
  std::uint32_t chunk_crc_ = 0;   // of the records
  std::uint64_t chunk_message_count_ = 0;
  std::uint64_t chunk_start_ns_ = 0;
  std::uint64_t chunk_end_ns_ = 0;
  std::chrono::steady_clock::time_point chunk_opened_at_{};
  std::vector<MessageIndex> chunk_message_indexes_;
  std::map<std::uint16_t, std::size_t> chunk_index_of_channel_;

  std::vector<std::byte> scratch_;  // one record being encoded
};

}  // namespace tidal::log
