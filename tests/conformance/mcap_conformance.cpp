// The C++ side of the MCAP conformance tests (mcap_spec.mjs, mcap_interop.mjs): Tidal's
// writer and readers driven from the command line, records printed as JSON.
//
//   mcap_conformance write-variant VARIANT.json OUT.mcap   the specification's test variant
//                                                          (records + features) written by Tidal
//   mcap_conformance read-stream FILE.mcap     every record, as the variants' JSON lists them
//   mcap_conformance read-indexed FILE.mcap    schemas, channels, messages (by time),
//                                              attachments, metadata, statistics via log::Reader
//   mcap_conformance write-log OUT.mcap none|zstd|lz4  a log of every message type, filled;
//                                              prints what it wrote as JSON
//   mcap_conformance read-log FILE.mcap        messages, attachments, metadata via log::Reader
//   mcap_conformance chunk-messages FILE.mcap  each chunk's place and messages
//   mcap_conformance write-until-killed OUT.mcap  writes a message a millisecond until killed,
//                                              a line "<sequence> <log time>" after each
//   mcap_conformance batch                     the commands above, one a line on stdin
//
// Exit 0, or 1 with the error on stderr (a log::Error: file, byte offset, fault), 2 on usage.
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <variant>

#include "log/check.hpp"
#include "log/error.hpp"
#include "log/reader.hpp"
#include "log/recover.hpp"
#include "log/stream.hpp"
#include "log/writer.hpp"
#include "msg/all.hpp"
#include "msg/buffer.hpp"
#include "msg/cdr.hpp"
#include "msg/json.hpp"
#include "msg/motion_field.hpp"
#include "support/message_filler.hpp"
#include "test_msgs/all.hpp"

namespace {

using namespace tidal;
using Json = msg::Json;  // keeps keys in the order written

// ---- the variants' JSON: integers as decimal strings, bytes as lists of them

std::string number(std::uint64_t value) {
  return std::to_string(value);
}

Json bytes_json(std::span<const std::byte> bytes) {
  Json list = Json::array();
  for (const std::byte b : bytes) list.push_back(number(std::to_integer<unsigned>(b)));
  return list;
}

template <typename Map>
Json map_json(const Map& map) {
  Json object = Json::object();
  for (const auto& [key, value] : map) {
    if constexpr (std::is_integral_v<std::decay_t<decltype(key)>>) {
      object[number(key)] = number(value);
    } else {
      object[key] = value;
    }
  }
  return object;
}

// {"type": T, "fields": [[name, value], ...]} with the names sorted, as the variants have it.
Json record_json(const char* type, std::map<std::string, Json> fields) {
  Json list = Json::array();
  for (auto& [name, value] : fields) list.push_back(Json::array({name, std::move(value)}));
  return {{"type", type}, {"fields", std::move(list)}};
}

Json to_json(const log::Header& r) {
  return record_json("Header", {{"library", r.library}, {"profile", r.profile}});
}
Json to_json(const log::Footer& r) {
  return record_json("Footer", {{"summary_crc", number(r.summary_crc)},
                                {"summary_offset_start", number(r.summary_offset_start)},
                                {"summary_start", number(r.summary_start)}});
}
Json to_json(const log::Schema& r) {
  return record_json("Schema", {{"data", bytes_json(r.data)},
                                {"encoding", r.encoding},
                                {"id", number(r.id)},
                                {"name", r.name}});
}
Json to_json(const log::Channel& r) {
  return record_json("Channel", {{"id", number(r.id)},
                                 {"message_encoding", r.message_encoding},
                                 {"metadata", map_json(r.metadata)},
                                 {"schema_id", number(r.schema_id)},
                                 {"topic", r.topic}});
}
Json to_json(const log::Message& r) {
  return record_json("Message", {{"channel_id", number(r.channel_id)},
                                 {"data", bytes_json(r.data)},
                                 {"log_time", number(r.log_time_ns)},
                                 {"publish_time", number(r.publish_time_ns)},
                                 {"sequence", number(r.sequence)}});
}
Json to_json(const log::ChunkIndex& r) {
  return record_json("ChunkIndex", {{"chunk_length", number(r.chunk_length)},
                                    {"chunk_start_offset", number(r.chunk_start_offset)},
                                    {"compressed_size", number(r.compressed_size)},
                                    {"compression", r.compression},
                                    {"message_end_time", number(r.message_end_time_ns)},
                                    {"message_index_length", number(r.message_index_length)},
                                    {"message_index_offsets", map_json(r.message_index_offsets)},
                                    {"message_start_time", number(r.message_start_time_ns)},
                                    {"uncompressed_size", number(r.uncompressed_size)}});
}
Json to_json(const log::Attachment& r) {
  return record_json("Attachment", {{"create_time", number(r.create_time_ns)},
                                    {"data", bytes_json(r.data)},
                                    {"log_time", number(r.log_time_ns)},
                                    {"media_type", r.media_type},
                                    {"name", r.name}});
}
Json to_json(const log::AttachmentIndex& r) {
  return record_json("AttachmentIndex", {{"create_time", number(r.create_time_ns)},
                                         {"data_size", number(r.data_size)},
                                         {"length", number(r.length)},
                                         {"log_time", number(r.log_time_ns)},
                                         {"media_type", r.media_type},
                                         {"name", r.name},
                                         {"offset", number(r.offset)}});
}
Json to_json(const log::Statistics& r) {
  return record_json("Statistics", {{"attachment_count", number(r.attachment_count)},
                                    {"channel_count", number(r.channel_count)},
                                    {"channel_message_counts", map_json(r.channel_message_counts)},
                                    {"chunk_count", number(r.chunk_count)},
                                    {"message_count", number(r.message_count)},
                                    {"message_end_time", number(r.message_end_time_ns)},
                                    {"message_start_time", number(r.message_start_time_ns)},
                                    {"metadata_count", number(r.metadata_count)},
                                    {"schema_count", number(r.schema_count)}});
}
Json to_json(const log::Metadata& r) {
  return record_json("Metadata", {{"metadata", map_json(r.metadata)}, {"name", r.name}});
}
Json to_json(const log::MetadataIndex& r) {
  return record_json(
      "MetadataIndex",
      {{"length", number(r.length)}, {"name", r.name}, {"offset", number(r.offset)}});
}
Json to_json(const log::SummaryOffset& r) {
  return record_json("SummaryOffset", {{"group_length", number(r.group_length)},
                                       {"group_opcode", number(r.group_opcode)},
                                       {"group_start", number(r.group_start)}});
}
Json to_json(const log::DataEnd& r) {
  return record_json("DataEnd", {{"data_section_crc", number(r.data_section_crc)}});
}
Json to_json(const log::Chunk&) {
  return nullptr;
}  // the variants list what it holds
Json to_json(const log::MessageIndex&) {
  return nullptr;
}  // the variants leave them out

// ---- reading a variant's records

std::map<std::string, Json> fields_of(const Json& record) {
  std::map<std::string, Json> fields;
  for (const Json& pair : record.at("fields")) fields[pair.at(0)] = pair.at(1);
  return fields;
}

std::uint64_t integer(const Json& value) {
  return std::stoull(value.get<std::string>());
}

std::vector<std::byte> bytes_of(const Json& list) {
  std::vector<std::byte> bytes;
  for (const Json& item : list) bytes.push_back(static_cast<std::byte>(integer(item)));
  return bytes;
}

log::StringMap string_map(const Json& object) {
  log::StringMap map;
  for (const auto& [key, value] : object.items()) map[key] = value.get<std::string>();
  return map;
}

void expect_id(std::uint64_t wanted, std::uint16_t got, const char* what) {
  if (wanted != got)
    throw std::runtime_error(
        fmt::format("the writer gave {} id {}, the variant has {}", what, got, wanted));
}

// Writes the data section's records with Tidal's writer, with the variant's features; the
// writer makes the summary itself.
int write_variant(const std::string& variant_path, const std::string& out_path) {
  const Json variant = Json::parse(std::ifstream(variant_path));
  std::set<std::string> features;
  for (const Json& feature : variant.at("meta").at("variant").at("features"))
    features.insert(feature.get<std::string>());
  const auto has = [&](const char* feature) { return features.contains(feature); };
  const Json& records = variant.at("records");
  const auto header = fields_of(records.at(0));

  log::WriterOptions options;
  options.profile = header.at("profile").get<std::string>();
  options.library = header.at("library").get<std::string>();
  options.compression = log::Compression::None;
  options.chunked = has("ch");
  options.chunk_bytes = std::size_t{1} << 40;  // one chunk, as the variants have
  options.chunk_max_age = std::chrono::hours(1000);
  options.message_indexes = has("mx");
  options.chunk_indexes = has("chx");
  options.attachment_indexes = has("ax");
  options.metadata_indexes = has("mdx");
  options.statistics = has("st");
  options.repeated_schemas = has("rsh");
  options.repeated_channels = has("rch");
  options.summary_offsets = has("sum");
  if (has("pad")) options.record_padding = {std::byte{0x01}, std::byte{0xff}, std::byte{0xff}};

  log::Writer writer(out_path, options);
  for (const Json& record : records) {
    const std::string type = record.at("type");
    auto f = fields_of(record);
    if (type == "DataEnd") break;  // the summary comes from the writer
    if (type == "Schema") {
      const auto data = bytes_of(f.at("data"));
      expect_id(integer(f.at("id")),
                writer.add_schema(f.at("name").get<std::string>(),
                                  f.at("encoding").get<std::string>(), data),
                "a schema");
    } else if (type == "Channel") {
      expect_id(integer(f.at("id")),
                writer.add_channel(f.at("topic").get<std::string>(),
                                   static_cast<std::uint16_t>(integer(f.at("schema_id"))),
                                   f.at("message_encoding").get<std::string>(),
                                   string_map(f.at("metadata"))),
                "a channel");
    } else if (type == "Message") {
      const auto data = bytes_of(f.at("data"));
      writer.write({static_cast<std::uint16_t>(integer(f.at("channel_id"))),
                    static_cast<std::uint32_t>(integer(f.at("sequence"))),
                    integer(f.at("log_time")), integer(f.at("publish_time")), data});
    } else if (type == "Attachment") {
      writer.attach({integer(f.at("log_time")), integer(f.at("create_time")),
                     f.at("name").get<std::string>(), f.at("media_type").get<std::string>(),
                     bytes_of(f.at("data")), 0});
    } else if (type == "Metadata") {
      writer.write_metadata({f.at("name").get<std::string>(), string_map(f.at("metadata"))});
    } else if (type != "Header") {
      throw std::runtime_error("a " + type + " record in the data section of " + variant_path);
    }
  }
  writer.close();
  return 0;
}

int read_stream(const std::string& path) {
  log::RecordStream stream(path);
  Json records = Json::array();
  while (const log::Record* record = stream.next()) {
    Json json = std::visit([](const auto& r) { return to_json(r); }, *record);
    if (!json.is_null()) records.push_back(std::move(json));
  }
  std::cout << Json{{"records", records}}.dump() << '\n';
  return 0;
}

int read_indexed(const std::string& path) {
  const log::Reader reader(path);
  Json out;
  out["used_summary"] = reader.used_summary();
  out["header"] = to_json(reader.header());
  out["schemas"] = Json::array();
  for (const auto& [id, schema] : reader.schemas()) out["schemas"].push_back(to_json(schema));
  out["channels"] = Json::array();
  for (const auto& [id, channel] : reader.channels()) out["channels"].push_back(to_json(channel));
  out["messages"] = Json::array();
  auto cursor = reader.messages();
  while (auto message = cursor.next()) out["messages"].push_back(to_json(message->message));
  out["attachments"] = Json::array();
  for (const auto& index : reader.attachment_indexes())
    out["attachments"].push_back(to_json(reader.read_attachment(index)));
  out["metadata"] = Json::array();
  for (const auto& index : reader.metadata_indexes())
    out["metadata"].push_back(to_json(reader.read_metadata(index)));
  out["statistics"] = reader.statistics() ? to_json(*reader.statistics()) : Json();
  std::cout << out.dump() << '\n';
  return 0;
}

// ---- Tidal logs for the npm readers

std::string hex(std::span<const std::byte> bytes) {
  std::string out;
  for (const std::byte b : bytes) out += fmt::format("{:02x}", std::to_integer<unsigned>(b));
  return out;
}

constexpr int kSeeds = 6;

int write_log(const std::string& path, const std::string& compression_name) {
  const auto compression = log::compression_from_name(compression_name);
  if (!compression) {
    std::cerr << "mcap_conformance: unknown compression " << compression_name << '\n';
    return 2;
  }
  log::WriterOptions options;
  options.compression = *compression;
  options.chunk_bytes = 4096;  // many chunks, so the indexes have work
  log::Writer writer(path, options);

  std::vector<const msg::Descriptor*> types;
  for (const msg::Descriptor* type : msg::all_descriptors()) types.push_back(type);
  for (const msg::Descriptor* type : msg::test::all_descriptors()) types.push_back(type);
  std::map<const msg::Descriptor*, std::uint16_t> channel_of;
  for (const msg::Descriptor* type : types)
    channel_of[type] =
        writer.add_channel(std::string("/conformance/") + std::string(type->name), *type);

  Json expected;
  expected["messages"] = Json::array();
  std::uint64_t log_time_ns = 1'700'000'000'000'000'000;
  // Written with their bytes' owner: the writer copies small ones and keeps large ones.
  const auto write_message = [&](const msg::Descriptor& type, const void* value, int seed) {
    const auto cdr = std::make_shared<const std::vector<std::byte>>(msg::encode_cdr(type, value));
    log_time_ns += 1'000'000;
    const log::Message message{channel_of[&type], static_cast<std::uint32_t>(seed), log_time_ns,
                               log_time_ns - 500, *cdr};
    writer.write(message, cdr);
    expected["messages"].push_back(
        {{"topic", std::string("/conformance/") + std::string(type.name)},
         {"type", type.type_name},
         {"sequence", seed},
         {"log_time", number(message.log_time_ns)},
         {"publish_time", number(message.publish_time_ns)},
         {"value", msg::to_json(type, value)},
         {"cdr_hex", hex(*cdr)}});
  };
  for (int seed = 0; seed < kSeeds; ++seed) {
    for (const msg::Descriptor* type : types) {
      msg::Buffer buffer(*type, testing::kFillTrailingCapacity);
      testing::Random random(msg::fnv1a_64(type->type_name) + 100 +
                             static_cast<std::uint64_t>(seed));
      if (seed > 0)
        testing::fill_message(*type, static_cast<std::byte*>(buffer.data()), seed, random);
      write_message(*type, buffer.data(), seed);
    }
    // A field large enough that an uncompressed log writes it from the caller's buffer
    // (Writer::kBorrowBytes), as tidal record does.
    msg::Buffer field_buffer(msg::MotionField::descriptor(), 20'000);
    auto& field = *static_cast<msg::MotionField*>(field_buffer.data());
    field.header.seq = static_cast<std::uint64_t>(seed);
    field.size = {20, 25, 13};
    field.displacement_mm.resize(19'500);
    for (std::size_t i = 0; i < field.displacement_mm.size(); ++i)
      field.displacement_mm[i] = static_cast<float>(seed) + static_cast<float>(i) * 0.25f;
    write_message(msg::MotionField::descriptor(), &field, seed);
  }
  const std::string launch = "[station]\nname = \"conformance\"\n";
  const log::Attachment attachment{log_time_ns,
                                   42,
                                   "station.toml",
                                   "application/toml",
                                   std::vector<std::byte>(std::as_bytes(std::span(launch)).begin(),
                                                          std::as_bytes(std::span(launch)).end()),
                                   0};
  writer.attach(attachment);
  const log::Metadata metadata{"tidal.recording",
                               {{"missed./conformance/Clock", "0"}, {"patient", "B"}}};
  writer.write_metadata(metadata);
  writer.close();
  expected["attachments"] = Json::array({{{"name", attachment.name},
                                          {"media_type", attachment.media_type},
                                          {"log_time", number(attachment.log_time_ns)},
                                          {"create_time", number(attachment.create_time_ns)},
                                          {"data_hex", hex(attachment.data)}}});
  expected["metadata"] = Json::array({{{"name", metadata.name}, {"metadata", metadata.metadata}}});
  std::cout << expected.dump() << '\n';
  return 0;
}

int read_log(const std::string& path) {
  const log::Reader reader(path);
  Json out;
  out["used_summary"] = reader.used_summary();
  out["messages"] = Json::array();
  auto cursor = reader.messages();
  while (auto view = cursor.next()) {
    out["messages"].push_back({{"topic", view->channel->topic},
                               {"schema", view->schema ? view->schema->name : ""},
                               {"sequence", view->message.sequence},
                               {"log_time", number(view->message.log_time_ns)},
                               {"publish_time", number(view->message.publish_time_ns)},
                               {"data_hex", hex(view->message.data)}});
  }
  out["attachments"] = Json::array();
  for (const auto& index : reader.attachment_indexes()) {
    const log::Attachment attachment = reader.read_attachment(index);
    out["attachments"].push_back({{"name", attachment.name},
                                  {"media_type", attachment.media_type},
                                  {"log_time", number(attachment.log_time_ns)},
                                  {"create_time", number(attachment.create_time_ns)},
                                  {"data_hex", hex(attachment.data)}});
  }
  out["metadata"] = Json::array();
  for (const auto& index : reader.metadata_indexes()) {
    const log::Metadata metadata = reader.read_metadata(index);
    out["metadata"].push_back({{"name", metadata.name}, {"metadata", metadata.metadata}});
  }
  std::cout << out.dump() << '\n';
  return 0;
}

// ---- logs for the recovery tests (mcap_recover.mjs)

const log::Record* next_or_fault(log::RecordStream& stream, std::string& fault) {
  try {
    return stream.next();
  } catch (const log::Error& error) {
    fault = error.what();
    return nullptr;
  }
}

// Each whole chunk of a log: where it starts and ends, and its messages. A damaged or cut log
// gives the chunks before the damage (a stream returns only whole, CRC-checked chunks).
int chunk_messages(const std::string& path) {
  log::RecordStream stream(path);
  std::map<std::uint16_t, std::string> topics;
  Json chunks = Json::array();
  std::string fault;
  while (const log::Record* record = next_or_fault(stream, fault)) {
    if (const auto* channel = std::get_if<log::Channel>(record))
      topics[channel->id] = channel->topic;
    if (std::holds_alternative<log::Chunk>(*record) && !stream.offset_in_chunk()) {
      chunks.push_back({{"start", stream.record_offset()},
                        {"end", stream.record_offset() + stream.record_length()},
                        {"messages", Json::array()}});
    } else if (const auto* message = std::get_if<log::Message>(record);
               message && stream.offset_in_chunk()) {
      chunks.back()["messages"].push_back({{"topic", topics[message->channel_id]},
                                           {"sequence", message->sequence},
                                           {"log_time", number(message->log_time_ns)}});
    }
  }
  std::cout << Json{{"chunks", chunks}, {"fault", fault}}.dump() << '\n';
  return 0;
}

// A recorder's life until SIGKILL: a message every millisecond (a surrogate sample, and every
// tenth one a 4 KiB blob) into a log whose chunks close after 1 s, as `tidal record` writes.
// After each write() returns, one line "<sequence> <log time ns>" on stdout.
int write_until_killed(const std::string& path) {
  std::chrono::steady_clock::time_point now = std::chrono::steady_clock::now();
  log::WriterOptions options;
  options.chunk_max_age = std::chrono::seconds(1);
  options.now = [&now] { return now; };  // the clock of the log times, so they can be compared
  log::Writer writer(path, options);
  const auto surrogate =
      writer.add_channel("/breathing/surrogate", msg::SurrogateSample::descriptor());
  const auto blob = writer.add_channel("/blob", 0, "x-raw");
  msg::SurrogateSample sample;
  std::vector<std::byte> bytes(4096);
  const auto start = now;
  for (std::uint32_t sequence = 0;; ++sequence) {
    std::this_thread::sleep_until(start + std::chrono::milliseconds(sequence));
    now = std::chrono::steady_clock::now();
    const auto log_time_ns = static_cast<std::uint64_t>(now.time_since_epoch().count());
    if (sequence % 10 == 9) {
      std::fill(bytes.begin(), bytes.end(), static_cast<std::byte>(sequence));
      writer.write({blob, sequence, log_time_ns, log_time_ns, bytes});
    } else {
      sample.volume_ml = sequence * 0.5;
      writer.write({surrogate, sequence, log_time_ns, log_time_ns, msg::encode_cdr(sample)});
    }
    const std::string line = fmt::format("{} {}\n", sequence, log_time_ns);
    if (::write(STDOUT_FILENO, line.data(), line.size()) != static_cast<ssize_t>(line.size()))
      return 1;
  }
}

// The variant written, checked, recovered and the recovered log checked, in process: what
// `tidal log check` and `tidal log recover` do, without two process starts per variant.
int check_and_recover(const std::string& variant_path, const std::filesystem::path& folder) {
  const std::filesystem::path file =
      folder / (std::filesystem::path(variant_path).stem().string() + ".mcap");
  std::filesystem::path recovered = file;
  recovered.replace_extension(".recovered.mcap");
  if (const int status = write_variant(variant_path, file.string()); status != 0) return status;
  log::check(file);
  log::recover(file, recovered);
  log::check(recovered);
  std::filesystem::remove(file);
  std::filesystem::remove(recovered);
  return 0;
}

// Runs one command; its exit code, its error in `error`.
int run(const std::vector<std::string>& args, std::string& error) {
  try {
    if (args.size() == 3 && args[0] == "write-variant") return write_variant(args[1], args[2]);
    if (args.size() == 3 && args[0] == "check-and-recover")
      return check_and_recover(args[1], args[2]);
    if (args.size() == 2 && args[0] == "read-stream") return read_stream(args[1]);
    if (args.size() == 2 && args[0] == "read-indexed") return read_indexed(args[1]);
    if (args.size() == 3 && args[0] == "write-log") return write_log(args[1], args[2]);
    if (args.size() == 2 && args[0] == "read-log") return read_log(args[1]);
    if (args.size() == 2 && args[0] == "chunk-messages") return chunk_messages(args[1]);
    if (args.size() == 2 && args[0] == "write-until-killed") return write_until_killed(args[1]);
  } catch (const std::exception& fault) {  // log::Error, and a variant this tool cannot read
    error = fault.what();
    return 1;
  }
  error =
      "usage: mcap_conformance write-variant VARIANT.json OUT.mcap |"
      " check-and-recover VARIANT.json FOLDER | read-stream FILE |"
      " read-indexed FILE | write-log OUT none|zstd|lz4 | read-log FILE | chunk-messages FILE |"
      " write-until-killed OUT | batch";
  return 2;
}

// `batch`: one command a line on stdin, as a JSON array of its arguments; for each, one
// line {"status", "stdout", "stderr"} on stdout. Saves a process per command.
int run_batch() {
  std::string line;
  while (std::getline(std::cin, line)) {
    std::ostringstream captured;
    std::streambuf* const saved = std::cout.rdbuf(captured.rdbuf());
    std::string error;
    const int status = run(Json::parse(line).get<std::vector<std::string>>(), error);
    std::cout.rdbuf(saved);
    std::cout << Json{{"status", status}, {"stdout", captured.str()}, {"stderr", error}}.dump()
              << '\n';
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.size() == 1 && args[0] == "batch") return run_batch();
  std::string error;
  const int status = run(args, error);
  if (status != 0) std::cerr << error << '\n';
  return status;
}
