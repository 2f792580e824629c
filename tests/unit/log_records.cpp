#include "log/records.hpp"

#include <gtest/gtest.h>

#include <cstring>
#include <string>

namespace tidal::log {
namespace {

std::vector<std::byte> bytes(std::initializer_list<int> values) {
  std::vector<std::byte> out;
  for (int v : values) out.push_back(static_cast<std::byte>(v));
  return out;
}

std::span<const std::byte> text_bytes(std::string_view text) {
  return std::as_bytes(std::span(text.data(), text.size()));
}

// The content of the single record in `record`, its prefix checked.
std::span<const std::byte> content_of(const std::vector<std::byte>& record, Opcode opcode) {
  EXPECT_GE(record.size(), kRecordPrefixBytes);
  const RecordPrefix prefix = parse_prefix(std::span(record).first<kRecordPrefixBytes>());
  EXPECT_EQ(prefix.opcode, static_cast<std::uint8_t>(opcode));
  EXPECT_EQ(prefix.length, record.size() - kRecordPrefixBytes);
  return std::span(record).subspan(kRecordPrefixBytes);
}

TEST(Records, Crc32IsTheIeeeCrcZlibComputes) {
  EXPECT_EQ(crc32(text_bytes("123456789")), 0xCBF43926u);  // the CRC-32 check value
  EXPECT_EQ(crc32(text_bytes("6789"), crc32(text_bytes("12345"))), 0xCBF43926u);
  EXPECT_EQ(crc32({}), 0u);
  const auto large = std::vector<std::byte>(3'000'000, std::byte{0x5a});  // beyond any one piece
  EXPECT_EQ(crc32(large),
            crc32(std::span(large).subspan(1'000'000), crc32(std::span(large).first(1'000'000))));
}

TEST(Records, Crc32CombineJoinsTheCrcsOfTwoPartsWithoutTheirBytes) {
  EXPECT_EQ(crc32_combine(crc32(text_bytes("12345")), crc32(text_bytes("6789")), 4), 0xCBF43926u);
  EXPECT_EQ(crc32_combine(crc32(text_bytes("123456789")), 0, 0), 0xCBF43926u);
}

TEST(Records, HeaderHasTheBytesTheSpecificationGives) {
  std::vector<std::byte> out;
  const std::size_t appended = append_record(out, Header{"ros2", "x"});
  EXPECT_EQ(appended, out.size());
  EXPECT_EQ(
      out, bytes({0x01, 13, 0, 0, 0, 0, 0, 0, 0, 4, 0, 0, 0, 'r', 'o', 's', '2', 1, 0, 0, 0, 'x'}));
}

TEST(Records, RoundTripsEveryRecordType) {
  std::vector<std::byte> out;
  const Schema schema{7, "tidal_msgs/msg/Clock", "ros2msg", bytes({1, 2, 3})};
  append_record(out, schema);
  Schema schema_back;
  ASSERT_EQ(parse(content_of(out, Opcode::Schema), schema_back), std::nullopt);
  EXPECT_EQ(schema_back.id, 7);
  EXPECT_EQ(schema_back.name, schema.name);
  EXPECT_EQ(schema_back.encoding, "ros2msg");
  EXPECT_EQ(schema_back.data, schema.data);

  out.clear();
  const Channel channel{3, 7, "/station/clock", "cdr", {{"a", "1"}, {"offered_qos_profiles", ""}}};
  append_record(out, channel);
  Channel channel_back;
  ASSERT_EQ(parse(content_of(out, Opcode::Channel), channel_back), std::nullopt);
  EXPECT_EQ(channel_back.id, 3);
  EXPECT_EQ(channel_back.schema_id, 7);
  EXPECT_EQ(channel_back.topic, "/station/clock");
  EXPECT_EQ(channel_back.message_encoding, "cdr");
  EXPECT_EQ(channel_back.metadata, channel.metadata);

  out.clear();
  const auto data = bytes({9, 8, 7, 6});
  append_record(out, Message{3, 42, 1'000'000'007, 999, data});
  Message message_back;
  ASSERT_EQ(parse(content_of(out, Opcode::Message), message_back), std::nullopt);
  EXPECT_EQ(message_back.channel_id, 3);
  EXPECT_EQ(message_back.sequence, 42u);
  EXPECT_EQ(message_back.log_time_ns, 1'000'000'007u);
  EXPECT_EQ(message_back.publish_time_ns, 999u);
  EXPECT_TRUE(std::ranges::equal(message_back.data, data));

  out.clear();
  const ChunkIndex chunk_index{5, 9, 100, 200, {{1, 300}, {4, 340}}, 60, "zstd", 150, 400};
  append_record(out, chunk_index);
  ChunkIndex chunk_index_back;
  ASSERT_EQ(parse(content_of(out, Opcode::ChunkIndex), chunk_index_back), std::nullopt);
  EXPECT_EQ(chunk_index_back.message_start_time_ns, 5u);
  EXPECT_EQ(chunk_index_back.message_end_time_ns, 9u);
  EXPECT_EQ(chunk_index_back.chunk_start_offset, 100u);
  EXPECT_EQ(chunk_index_back.chunk_length, 200u);
  EXPECT_EQ(chunk_index_back.message_index_offsets, chunk_index.message_index_offsets);
  EXPECT_EQ(chunk_index_back.message_index_length, 60u);
  EXPECT_EQ(chunk_index_back.compression, "zstd");
  EXPECT_EQ(chunk_index_back.compressed_size, 150u);
  EXPECT_EQ(chunk_index_back.uncompressed_size, 400u);

  out.clear();
  const MessageIndex message_index{4, {{10, 0}, {5, 33}}};
  append_record(out, message_index);
  MessageIndex message_index_back;
  ASSERT_EQ(parse(content_of(out, Opcode::MessageIndex), message_index_back), std::nullopt);
  EXPECT_EQ(message_index_back.channel_id, 4);
  EXPECT_EQ(message_index_back.records, message_index.records);

  out.clear();
  const Statistics statistics{10, 2, 3, 1, 4, 5, 100, 200, {{1, 6}, {2, 4}}};
  append_record(out, statistics);
  Statistics statistics_back;
  ASSERT_EQ(parse(content_of(out, Opcode::Statistics), statistics_back), std::nullopt);
  EXPECT_EQ(statistics_back.message_count, 10u);
  EXPECT_EQ(statistics_back.schema_count, 2);
  EXPECT_EQ(statistics_back.channel_count, 3u);
  EXPECT_EQ(statistics_back.attachment_count, 1u);
  EXPECT_EQ(statistics_back.metadata_count, 4u);
  EXPECT_EQ(statistics_back.chunk_count, 5u);
  EXPECT_EQ(statistics_back.message_start_time_ns, 100u);
  EXPECT_EQ(statistics_back.message_end_time_ns, 200u);
  EXPECT_EQ(statistics_back.channel_message_counts, statistics.channel_message_counts);

  out.clear();
  append_record(out, AttachmentIndex{11, 22, 33, 44, 55, "launch.toml", "application/toml"});
  AttachmentIndex attachment_index_back;
  ASSERT_EQ(parse(content_of(out, Opcode::AttachmentIndex), attachment_index_back), std::nullopt);
  EXPECT_EQ(attachment_index_back.offset, 11u);
  EXPECT_EQ(attachment_index_back.length, 22u);
  EXPECT_EQ(attachment_index_back.log_time_ns, 33u);
  EXPECT_EQ(attachment_index_back.create_time_ns, 44u);
  EXPECT_EQ(attachment_index_back.data_size, 55u);
  EXPECT_EQ(attachment_index_back.name, "launch.toml");
  EXPECT_EQ(attachment_index_back.media_type, "application/toml");

  out.clear();
  append_record(out, Metadata{"tidal.recording", {{"missed", "3"}}});
  Metadata metadata_back;
  ASSERT_EQ(parse(content_of(out, Opcode::Metadata), metadata_back), std::nullopt);
  EXPECT_EQ(metadata_back.name, "tidal.recording");
  EXPECT_EQ(metadata_back.metadata, (StringMap{{"missed", "3"}}));

  out.clear();
  append_record(out, MetadataIndex{1, 2, "m"});
  MetadataIndex metadata_index_back;
  ASSERT_EQ(parse(content_of(out, Opcode::MetadataIndex), metadata_index_back), std::nullopt);
  EXPECT_EQ(metadata_index_back.offset, 1u);
  EXPECT_EQ(metadata_index_back.length, 2u);
  EXPECT_EQ(metadata_index_back.name, "m");

  out.clear();
  append_record(out, SummaryOffset{0x08, 1234, 99});
  SummaryOffset summary_offset_back;
  ASSERT_EQ(parse(content_of(out, Opcode::SummaryOffset), summary_offset_back), std::nullopt);
  EXPECT_EQ(summary_offset_back.group_opcode, 0x08);
  EXPECT_EQ(summary_offset_back.group_start, 1234u);
  EXPECT_EQ(summary_offset_back.group_length, 99u);

  out.clear();
  append_record(out, Footer{10, 20, 30});
  EXPECT_EQ(out.size(), kFooterRecordBytes);
  Footer footer_back;
  ASSERT_EQ(parse(content_of(out, Opcode::Footer), footer_back), std::nullopt);
  EXPECT_EQ(footer_back.summary_start, 10u);
  EXPECT_EQ(footer_back.summary_offset_start, 20u);
  EXPECT_EQ(footer_back.summary_crc, 30u);

  out.clear();
  append_record(out, DataEnd{0xdeadbeef});
  DataEnd data_end_back;
  ASSERT_EQ(parse(content_of(out, Opcode::DataEnd), data_end_back), std::nullopt);
  EXPECT_EQ(data_end_back.data_section_crc, 0xdeadbeefu);
}

TEST(Records, AChunkPrefixAndItsRecordsAreTheWholeChunkRecord) {
  const auto records = bytes({5, 4, 3, 2, 1});
  const Chunk chunk{1, 2, 5, crc32(records), "lz4", records};
  std::vector<std::byte> whole;
  append_record(whole, chunk);
  std::vector<std::byte> pieces;
  append_chunk_prefix(pieces, chunk, records.size());
  pieces.insert(pieces.end(), records.begin(), records.end());
  EXPECT_EQ(pieces, whole);
  Chunk back;
  ASSERT_EQ(parse(content_of(whole, Opcode::Chunk), back), std::nullopt);
  EXPECT_EQ(back.compression, "lz4");
  EXPECT_EQ(back.uncompressed_crc, crc32(records));
  EXPECT_TRUE(std::ranges::equal(back.records, records));
}

TEST(Records, AttachmentCrcCoversTheFieldsBeforeIt) {
  std::vector<std::byte> out;
  append_record(out, Attachment{1, 2, "a.txt", "text/plain", bytes({'h', 'i'}), 0});
  std::vector<std::byte> content(out.begin() + kRecordPrefixBytes, out.end());
  Attachment back;
  ASSERT_EQ(parse(content, back), std::nullopt);
  EXPECT_EQ(back.crc, crc32(std::span(content).first(content.size() - 4)));
  EXPECT_TRUE(attachment_crc_matches(content, back));

  content[content.size() - 5] ^= std::byte{1};  // the last data byte
  ASSERT_EQ(parse(content, back), std::nullopt);
  EXPECT_FALSE(attachment_crc_matches(content, back));
  std::memset(content.data() + content.size() - 4, 0, 4);  // CRC 0: not available
  ASSERT_EQ(parse(content, back), std::nullopt);
  EXPECT_TRUE(attachment_crc_matches(content, back));
}

TEST(Records, IgnoresBytesAfterTheKnownFields) {
  const auto padding = bytes({0x01, 0xff, 0xff});
  std::vector<std::byte> out;
  append_record(out, Channel{1, 0, "/a", "json", {}}, padding);
  Channel back;
  ASSERT_EQ(parse(content_of(out, Opcode::Channel), back), std::nullopt);
  EXPECT_EQ(back.topic, "/a");
  EXPECT_EQ(back.message_encoding, "json");
  EXPECT_TRUE(std::ranges::equal(std::span(out).last(3), padding));
}

TEST(Records, NamesTheFieldThatRunsPastTheRecord) {
  std::vector<std::byte> out;
  append_record(out, Channel{1, 2, "/breathing/surrogate", "cdr", {{"k", "v"}}});
  const auto content = std::span<const std::byte>(out).subspan(kRecordPrefixBytes);
  // Every shorter content fails, saying which field does not fit.
  for (std::size_t size = 0; size < content.size(); ++size) {
    Channel channel;
    const auto fault = parse(content.first(size), channel);
    ASSERT_TRUE(fault.has_value()) << size;
    EXPECT_EQ(fault->rfind("Channel: ", 0), 0u) << *fault;
  }
  Channel channel;
  EXPECT_EQ(*parse(content.first(12), channel), "Channel: the topic needs 20 bytes, 4 are left");
}

TEST(Records, RefusesLengthsBeyondTheRecordWithoutAllocatingThem) {
  // A schema whose name claims 4 GiB - 1 bytes, in a record of 10.
  const auto content = bytes({1, 0, 0xff, 0xff, 0xff, 0xff, 'a', 'b', 'c', 'd'});
  Schema schema;
  EXPECT_EQ(*parse(content, schema), "Schema: the name needs 4294967295 bytes, 4 are left");
  // A map whose byte length runs past the record.
  const auto metadata = bytes({0, 0, 0, 0, 100, 0, 0, 0, 1, 0, 0, 0, 'k'});
  Metadata parsed;
  EXPECT_EQ(*parse(metadata, parsed), "Metadata: the metadata needs 100 bytes, 5 are left");
  // A chunk whose records claim 2^63 bytes.
  std::vector<std::byte> chunk(8 * 3 + 4 + 4, std::byte{0});
  const std::uint64_t huge = std::uint64_t{1} << 63;
  chunk.resize(chunk.size() + 8);
  std::memcpy(chunk.data() + chunk.size() - 8, &huge, 8);
  Chunk parsed_chunk;
  EXPECT_EQ(*parse(chunk, parsed_chunk),
            "Chunk: the records field needs 9223372036854775808 bytes, 0 are left");
}

TEST(Records, NamesOpcodes) {
  EXPECT_EQ(opcode_name(0x08), "Chunk Index");
  EXPECT_EQ(opcode_name(0x0F), "Data End");
  EXPECT_EQ(opcode_name(0x80), "unknown (0x80)");
  EXPECT_EQ(opcode_name(0x00), "unknown (0x00)");
}

}  // namespace
}  // namespace tidal::log
