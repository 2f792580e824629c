#include "log/check.hpp"

#include <algorithm>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "log/error.hpp"
#include "log/stream.hpp"

namespace tidal::log {

namespace {

using std::to_string;

bool same(const Schema& a, const Schema& b) {
  return a.name == b.name && a.encoding == b.encoding && a.data == b.data;
}
bool same(const Channel& a, const Channel& b) {
  return a.schema_id == b.schema_id && a.topic == b.topic &&
         a.message_encoding == b.message_encoding && a.metadata == b.metadata;
}

// Counts per channel, leaving out channels with none (a writer may list those or not).
std::map<std::uint16_t, std::uint64_t> nonzero(std::map<std::uint16_t, std::uint64_t> counts) {
  std::erase_if(counts, [](const auto& entry) { return entry.second == 0; });
  return counts;
}

class Checker {
 public:
  Checker(const std::filesystem::path& file, CheckOptions options)
      : stream_(file, {.open_chunks = true, .max_chunk_bytes = options.max_chunk_bytes}) {}
  CheckSummary run();

 private:
  template <typename T>
  struct At {  // a summary record and where it is
    std::uint64_t offset;
    T record;
  };
  [[noreturn]] void fail(std::uint64_t offset, const std::string& fault) const {
    throw Error(stream_.file(), "at byte " + to_string(offset) + ": " + fault);
  }
  void define(const Schema& schema, std::uint64_t offset);
  void define(const Channel& channel, std::uint64_t offset);
  void in_chunk(const Record& record);
  void in_data(const Record& record);
  void in_summary(const Record& record);
  void start_chunk(const Chunk& chunk);
  void finish_chunk();
  void check_statistics() const;
  void check_chunk_indexes() const;
  void check_attachment_and_metadata_indexes() const;
  void check_summary_offsets() const;

  RecordStream stream_;
  std::uint64_t offset_ = 0;  // of the record being looked at (a chunk's, for its records)
  std::uint64_t length_ = 0;
  bool data_ended_ = false;
  std::map<std::uint16_t, Schema> schemas_;
  std::map<std::uint16_t, Channel> channels_;
  Statistics counted_;

  // Every chunk as its Chunk Index should read; the last one's messages and Message Index
  // records while they are read.
  std::vector<ChunkIndex> chunks_;
  bool chunk_open_ = false;
  std::map<std::uint16_t, std::vector<MessageIndexEntry>> chunk_messages_;
  std::map<std::uint16_t, At<std::vector<MessageIndexEntry>>> chunk_message_indexes_;
  std::uint64_t chunk_first_ns_ = 0, chunk_last_ns_ = 0;
  std::uint64_t message_indexes_ = 0;
  std::vector<AttachmentIndex> attachments_;
  std::vector<MetadataIndex> metadata_;

  // The summary.
  struct Place {
    std::uint8_t opcode;
    std::uint64_t offset, length;
  };
  std::vector<Place> summary_;
  std::optional<At<Statistics>> statistics_;
  std::vector<At<ChunkIndex>> chunk_indexes_;
  std::vector<At<AttachmentIndex>> attachment_indexes_;
  std::vector<At<MetadataIndex>> metadata_indexes_;
  std::vector<At<SummaryOffset>> summary_offsets_;
  std::optional<At<Footer>> footer_;
};

CheckSummary Checker::run() {
  while (const Record* record = stream_.next()) {
    offset_ = stream_.record_offset();
    length_ = stream_.record_length();
    if (stream_.offset_in_chunk()) {
      in_chunk(*record);
    } else if (!data_ended_) {
      in_data(*record);
    } else {
      in_summary(*record);
    }
  }
  const Footer& footer = footer_->record;  // the stream ends only after a Footer
  if (footer.summary_start == 0 && !summary_.empty())
    fail(footer_->offset, "the Footer says there is no summary, but " + to_string(summary_.size()) +
                              " records follow Data End");
  check_statistics();
  check_chunk_indexes();
  check_attachment_and_metadata_indexes();
  check_summary_offsets();
  return {footer_->offset + kFooterRecordBytes + sizeof kMagic, counted_.message_count,
          chunks_.size(), message_indexes_, summary_.size()};
}

void Checker::define(const Schema& schema, std::uint64_t offset) {
  if (schema.id == 0) fail(offset, "a Schema with id 0, which means \"no schema\"");
  const auto [known, added] = schemas_.emplace(schema.id, schema);
  if (!added && !same(known->second, schema))
    fail(offset, "Schema " + to_string(schema.id) + " is defined again, differently");
}

void Checker::define(const Channel& channel, std::uint64_t offset) {
  if (channel.schema_id != 0 && !schemas_.contains(channel.schema_id))
    fail(offset, "Channel " + to_string(channel.id) + " (" + channel.topic + ") names Schema " +
                     to_string(channel.schema_id) + ", which no Schema record before it defines");
  const auto [known, added] = channels_.emplace(channel.id, channel);
  if (!added && !same(known->second, channel))
    fail(offset, "Channel " + to_string(channel.id) + " is defined again, differently");
}

void Checker::in_chunk(const Record& record) {
  const std::uint64_t place = *stream_.offset_in_chunk();
  if (const auto* schema = std::get_if<Schema>(&record)) {
    define(*schema, offset_);
  } else if (const auto* channel = std::get_if<Channel>(&record)) {
    define(*channel, offset_);
  } else if (const auto* message = std::get_if<Message>(&record)) {
    if (!channels_.contains(message->channel_id))
      fail(offset_, "in the Chunk, at record byte " + to_string(place) + ": a Message on channel " +
                        to_string(message->channel_id) + ", which no Channel record defines");
    const ChunkIndex& chunk = chunks_.back();
    if (message->log_time_ns < chunk.message_start_time_ns ||
        message->log_time_ns > chunk.message_end_time_ns)
      fail(offset_, "in the Chunk, at record byte " + to_string(place) +
                        ": a Message at log time " + to_string(message->log_time_ns) +
                        ", outside the Chunk's times " + to_string(chunk.message_start_time_ns) +
                        " to " + to_string(chunk.message_end_time_ns));
    const bool first = chunk_messages_.empty();
    chunk_first_ns_ =
        first ? message->log_time_ns : std::min(chunk_first_ns_, message->log_time_ns);
    chunk_last_ns_ = first ? message->log_time_ns : std::max(chunk_last_ns_, message->log_time_ns);
    chunk_messages_[message->channel_id].push_back({message->log_time_ns, place});
    counted_.count_message(message->channel_id, message->log_time_ns);
  }
}

void Checker::in_data(const Record& record) {
  if (const auto* index = std::get_if<MessageIndex>(&record)) {
    if (!chunk_open_) fail(offset_, "a Message Index that does not follow a Chunk");
    if (!chunk_message_indexes_
             .emplace(index->channel_id,
                      At<std::vector<MessageIndexEntry>>{offset_, index->records})
             .second)
      fail(offset_, "a second Message Index for channel " + to_string(index->channel_id) +
                        " after the same Chunk");
    chunks_.back().message_index_offsets[index->channel_id] = offset_;
    chunks_.back().message_index_length += length_;
    ++message_indexes_;
    return;
  }
  finish_chunk();
  if (const auto* schema = std::get_if<Schema>(&record)) {
    define(*schema, offset_);
  } else if (const auto* channel = std::get_if<Channel>(&record)) {
    define(*channel, offset_);
  } else if (const auto* message = std::get_if<Message>(&record)) {
    if (!channels_.contains(message->channel_id))
      fail(offset_, "a Message on channel " + to_string(message->channel_id) +
                        ", which no Channel record before it defines");
    counted_.count_message(message->channel_id, message->log_time_ns);
  } else if (const auto* chunk = std::get_if<Chunk>(&record)) {
    start_chunk(*chunk);
  } else if (const auto* attachment = std::get_if<Attachment>(&record)) {
    attachments_.push_back({offset_, length_, attachment->log_time_ns, attachment->create_time_ns,
                            attachment->data.size(), attachment->name, attachment->media_type});
  } else if (const auto* metadata = std::get_if<Metadata>(&record)) {
    metadata_.push_back({offset_, length_, metadata->name});
  } else if (std::holds_alternative<DataEnd>(record)) {
    data_ended_ = true;
  } else if (!std::holds_alternative<Header>(record)) {
    fail(offset_, "a " + opcode_name(static_cast<std::uint8_t>(opcode_of(record))) +
                      " record in the data section; it belongs in the summary");
  } else if (offset_ != sizeof kMagic) {
    fail(offset_, "a second Header");
  }
}

void Checker::start_chunk(const Chunk& chunk) {
  chunks_.push_back({chunk.message_start_time_ns,
                     chunk.message_end_time_ns,
                     offset_,
                     length_,
                     {},
                     0,
                     chunk.compression,
                     chunk.records.size(),
                     chunk.uncompressed_size});
  chunk_open_ = true;
}

void Checker::finish_chunk() {
  if (!chunk_open_) return;
  chunk_open_ = false;
  const ChunkIndex& chunk = chunks_.back();
  if (!chunk_messages_.empty() && (chunk_first_ns_ != chunk.message_start_time_ns ||
                                   chunk_last_ns_ != chunk.message_end_time_ns))
    fail(chunk.chunk_start_offset,
         "the Chunk says its messages span log times " + to_string(chunk.message_start_time_ns) +
             " to " + to_string(chunk.message_end_time_ns) + ", they span " +
             to_string(chunk_first_ns_) + " to " + to_string(chunk_last_ns_));
  if (!chunk_message_indexes_.empty()) {  // an indexed chunk: every channel in it, exactly
    for (const auto& [channel, entries] : chunk_messages_) {
      if (!chunk_message_indexes_.contains(channel))
        fail(chunk.chunk_start_offset, "channel " + to_string(channel) + " has " +
                                           to_string(entries.size()) +
                                           " messages in the Chunk, but no Message Index");
    }
    for (auto& [channel, index] : chunk_message_indexes_) {
      std::vector<MessageIndexEntry> messages;
      if (auto found = chunk_messages_.find(channel); found != chunk_messages_.end())
        messages = found->second;
      const auto order = [](const MessageIndexEntry& a, const MessageIndexEntry& b) {
        return std::pair(a.log_time_ns, a.offset) < std::pair(b.log_time_ns, b.offset);
      };
      std::ranges::sort(messages, order);
      std::ranges::sort(index.record, order);
      if (index.record != messages)
        fail(index.offset,
             "the Message Index of channel " + to_string(channel) + " lists " +
                 to_string(index.record.size()) + " messages that are not those in the Chunk (" +
                 to_string(messages.size()) + " messages, each with its log time and place)");
    }
  }
  chunk_messages_.clear();
  chunk_message_indexes_.clear();
}

void Checker::in_summary(const Record& record) {
  if (const auto* footer = std::get_if<Footer>(&record)) {
    footer_ = {offset_, *footer};
    return;
  }
  summary_.push_back({static_cast<std::uint8_t>(opcode_of(record)), offset_, length_});
  if (const auto* schema = std::get_if<Schema>(&record)) {
    const auto known = schemas_.find(schema->id);
    if (schema->id == 0 || (known != schemas_.end() && !same(known->second, *schema)))
      fail(offset_, "the summary's Schema " + to_string(schema->id) +
                        " is not the one the data section defines");
  } else if (const auto* channel = std::get_if<Channel>(&record)) {
    const auto known = channels_.find(channel->id);
    if (known != channels_.end() && !same(known->second, *channel))
      fail(offset_, "the summary's Channel " + to_string(channel->id) +
                        " is not the one the data section defines");
  } else if (const auto* statistics = std::get_if<Statistics>(&record)) {
    if (statistics_) fail(offset_, "a second Statistics record");
    statistics_ = {offset_, *statistics};
  } else if (const auto* chunk = std::get_if<ChunkIndex>(&record)) {
    chunk_indexes_.push_back({offset_, *chunk});
  } else if (const auto* attachment = std::get_if<AttachmentIndex>(&record)) {
    attachment_indexes_.push_back({offset_, *attachment});
  } else if (const auto* metadata = std::get_if<MetadataIndex>(&record)) {
    metadata_indexes_.push_back({offset_, *metadata});
  } else if (const auto* group = std::get_if<SummaryOffset>(&record)) {
    summary_offsets_.push_back({offset_, *group});
  } else {
    fail(offset_, "a " + opcode_name(summary_.back().opcode) +
                      " record in the summary, where it does not belong");
  }
}

void Checker::check_statistics() const {
  if (!statistics_) return;
  const Statistics& stated = statistics_->record;
  const auto differs = [&](const char* what, std::uint64_t says, std::uint64_t counted) {
    if (says != counted)
      fail(statistics_->offset, std::string("the Statistics say ") + to_string(says) + " " + what +
                                    ", the file has " + to_string(counted));
  };
  differs("messages", stated.message_count, counted_.message_count);
  differs("schemas", stated.schema_count, schemas_.size());
  differs("channels", stated.channel_count, channels_.size());
  differs("attachments", stated.attachment_count, attachments_.size());
  differs("metadata records", stated.metadata_count, metadata_.size());
  differs("chunks", stated.chunk_count, chunks_.size());
  differs("as the first message's log time", stated.message_start_time_ns,
          counted_.message_start_time_ns);
  differs("as the last message's log time", stated.message_end_time_ns,
          counted_.message_end_time_ns);
  const auto stated_counts = nonzero(stated.channel_message_counts);
  const auto counted_counts = nonzero(counted_.channel_message_counts);
  for (const auto& [channel, count] : counted_counts) {
    const auto found = stated_counts.find(channel);
    differs(("messages on channel " + to_string(channel)).c_str(),
            found == stated_counts.end() ? 0 : found->second, count);
  }
  for (const auto& [channel, count] : stated_counts)
    differs(("messages on channel " + to_string(channel)).c_str(), count,
            counted_.channel_message_counts.contains(channel)
                ? counted_.channel_message_counts.at(channel)
                : 0);
}

void Checker::check_chunk_indexes() const {
  if (chunk_indexes_.empty()) return;
  std::map<std::uint64_t, const ChunkIndex*> by_offset;
  for (const ChunkIndex& chunk : chunks_) by_offset.emplace(chunk.chunk_start_offset, &chunk);
  std::map<std::uint64_t, std::uint64_t> indexed;  // chunk offset: Chunk Index offset
  for (const auto& entry : chunk_indexes_) {
    const std::uint64_t offset = entry.offset;  // (a lambda below cannot capture bindings)
    const ChunkIndex& index = entry.record;
    const auto found = by_offset.find(index.chunk_start_offset);
    if (found == by_offset.end())
      fail(offset, "a Chunk Index points at byte " + to_string(index.chunk_start_offset) +
                       ", where no Chunk starts");
    const ChunkIndex& chunk = *found->second;
    const auto wrong = [&](const char* what) {
      fail(offset, std::string("the Chunk Index of the Chunk at byte ") +
                       to_string(index.chunk_start_offset) + " has the wrong " + what);
    };
    if (index.chunk_length != chunk.chunk_length) wrong("length");
    if (index.message_start_time_ns != chunk.message_start_time_ns ||
        index.message_end_time_ns != chunk.message_end_time_ns)
      wrong("times");
    if (index.compression != chunk.compression) wrong("compression");
    if (index.compressed_size != chunk.compressed_size) wrong("compressed size");
    if (index.uncompressed_size != chunk.uncompressed_size) wrong("uncompressed size");
    if (index.message_index_offsets != chunk.message_index_offsets) wrong("Message Index offsets");
    if (index.message_index_length != chunk.message_index_length) wrong("Message Index length");
    if (!indexed.emplace(index.chunk_start_offset, offset).second)
      fail(offset,
           "a second Chunk Index for the Chunk at byte " + to_string(index.chunk_start_offset));
  }
  for (const ChunkIndex& chunk : chunks_) {
    if (!indexed.contains(chunk.chunk_start_offset))
      fail(chunk.chunk_start_offset, "the summary indexes other chunks but not this one");
  }
}

void Checker::check_attachment_and_metadata_indexes() const {
  if (!attachment_indexes_.empty()) {
    for (const auto& entry : attachment_indexes_) {
      const std::uint64_t offset = entry.offset;
      const AttachmentIndex& index = entry.record;
      const auto found = std::ranges::find_if(
          attachments_, [&](const AttachmentIndex& a) { return a.offset == index.offset; });
      if (found == attachments_.end() || found->length != index.length ||
          found->log_time_ns != index.log_time_ns ||
          found->create_time_ns != index.create_time_ns || found->data_size != index.data_size ||
          found->name != index.name || found->media_type != index.media_type)
        fail(offset, "an Attachment Index that does not match the Attachment at byte " +
                         to_string(index.offset));
    }
    if (attachment_indexes_.size() != attachments_.size())
      fail(attachment_indexes_.front().offset,
           "the summary indexes " + to_string(attachment_indexes_.size()) + " attachments of " +
               to_string(attachments_.size()));
  }
  if (!metadata_indexes_.empty()) {
    for (const auto& entry : metadata_indexes_) {
      const std::uint64_t offset = entry.offset;
      const MetadataIndex& index = entry.record;
      const auto found = std::ranges::find_if(
          metadata_, [&](const MetadataIndex& m) { return m.offset == index.offset; });
      if (found == metadata_.end() || found->length != index.length || found->name != index.name)
        fail(offset, "a Metadata Index that does not match the Metadata at byte " +
                         to_string(index.offset));
    }
    if (metadata_indexes_.size() != metadata_.size())
      fail(metadata_indexes_.front().offset,
           "the summary indexes " + to_string(metadata_indexes_.size()) + " metadata records of " +
               to_string(metadata_.size()));
  }
}

void Checker::check_summary_offsets() const {
  const Footer& footer = footer_->record;
  if (!summary_offsets_.empty() && footer.summary_offset_start != summary_offsets_.front().offset)
    fail(footer_->offset, "the Footer's summary_offset_start " +
                              to_string(footer.summary_offset_start) +
                              " is not where the Summary Offset records start (" +
                              to_string(summary_offsets_.front().offset) + ")");
  if (summary_offsets_.empty() && footer.summary_offset_start != 0)
    fail(footer_->offset, "the Footer's summary_offset_start " +
                              to_string(footer.summary_offset_start) +
                              " points at Summary Offset records, but there are none");
  for (const auto& entry : summary_offsets_) {
    const std::uint64_t offset = entry.offset;
    const SummaryOffset& group = entry.record;
    const auto first = std::ranges::find_if(
        summary_, [&](const Place& place) { return place.opcode == group.group_opcode; });
    std::uint64_t end = 0;
    bool together = true;  // the group's records follow each other
    for (auto place = first; place != summary_.end() && place->opcode == group.group_opcode;
         ++place)
      end = place->offset + place->length;
    for (const Place& place : summary_) {
      if (place.opcode == group.group_opcode && place.offset >= end) together = false;
    }
    if (first == summary_.end() || !together || group.group_start != first->offset ||
        group.group_length != end - first->offset)
      fail(offset, "the Summary Offset of the " + opcode_name(group.group_opcode) +
                       " group says bytes " + to_string(group.group_start) + " to " +
                       to_string(group.group_start + group.group_length) +
                       ", which is not where those records are");
  }
}

}  // namespace

CheckSummary check(const std::filesystem::path& file, CheckOptions options) {
  return Checker(file, options).run();
}

}  // namespace tidal::log
