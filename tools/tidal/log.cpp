// tidal log info | check | recover | cat: looking into MCAP logs (the work is libs/log's).
#include <fmt/chrono.h>
#include <fmt/format.h>
#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "cli.hpp"
#include "log/check.hpp"
#include "log/error.hpp"
#include "log/reader.hpp"
#include "log/recover.hpp"
#include "msg/buffer.hpp"
#include "msg/cdr.hpp"
#include "msg/descriptor.hpp"
#include "msg/json.hpp"
#include "program/output.hpp"

namespace tidal::cli {
namespace {

using json = msg::Json;

// The metadata record in which `tidal record` stores, per topic, how many messages it missed.
constexpr const char* kMissedMetadata = "tidal.missed";

// "2024-05-01 12:00:03.123456789 UTC" for a log time (nanoseconds since 1970, UTC).
std::string utc(std::uint64_t time_ns) {
  const std::chrono::sys_seconds seconds{std::chrono::seconds(time_ns / 1'000'000'000)};
  return fmt::format("{:%Y-%m-%d %H:%M:%S}.{:09} UTC", seconds, time_ns % 1'000'000'000);
}

std::string size_text(std::uint64_t bytes) {
  if (bytes < 10 * 1024) return fmt::format("{} bytes", bytes);
  if (bytes < 10 * 1024 * 1024) return fmt::format("{:.1f} KiB", bytes / 1024.0);
  return fmt::format("{:.1f} MiB", bytes / 1048576.0);
}

// A log whose bytes are damaged gets the hint that helps; a missing file does not.
log::Reader open_log(const std::string& file) {
  try {
    return log::Reader(file);
  } catch (const log::Error& e) {
    std::error_code error;
    if (!std::filesystem::is_regular_file(file, error)) throw;
    throw Failure(
        fmt::format("{}; `tidal log check` names the fault, `tidal log recover` "
                    "rebuilds a cut or damaged log",
                    e.what()));
  }
}

// ---- info

// Messages per channel: from the statistics, or counted when the file has none.
std::map<std::uint16_t, std::uint64_t> channel_counts(const log::Reader& reader,
                                                      std::uint64_t& first_ns,
                                                      std::uint64_t& last_ns) {
  if (const auto& statistics = reader.statistics()) {
    first_ns = statistics->message_start_time_ns;
    last_ns = statistics->message_end_time_ns;
    return statistics->channel_message_counts;
  }
  std::map<std::uint16_t, std::uint64_t> counts;
  auto cursor = reader.messages();
  bool first = true;
  while (auto view = cursor.next()) {
    ++counts[view->message.channel_id];
    if (first) first_ns = view->message.log_time_ns;
    first = false;
    last_ns = std::max(last_ns, view->message.log_time_ns);
  }
  return counts;
}

// The recorder's missed counts by topic, if the log has them: the newest record's value of
// each (a recorder writes the counts again as they change, each record holding them all).
std::map<std::string, std::string> missed_counts(const log::Reader& reader) {
  std::map<std::string, std::string> missed;
  for (const log::MetadataIndex& index : reader.metadata_indexes()) {
    if (index.name != kMissedMetadata) continue;
    for (const auto& [topic, count] : reader.read_metadata(index).metadata) missed[topic] = count;
  }
  return missed;
}

json missed_json(const std::string& count) {
  std::uint64_t value = 0;
  const auto [end, error] = std::from_chars(count.data(), count.data() + count.size(), value);
  if (error == std::errc() && end == count.data() + count.size()) return value;
  return count;  // not a number: shown as the recorder wrote it
}

json info_json(const log::Reader& reader) {
  std::uint64_t first_ns = 0, last_ns = 0;
  const auto counts = channel_counts(reader, first_ns, last_ns);
  const auto missed = missed_counts(reader);
  std::uint64_t total = 0;
  for (const auto& [channel, count] : counts) total += count;
  const double duration_s = (last_ns - first_ns) * 1e-9;
  json compression = json::object();
  for (const log::ChunkIndex& chunk : reader.chunk_indexes())
    compression[chunk.compression.empty() ? "none" : chunk.compression] =
        compression.value(chunk.compression.empty() ? "none" : chunk.compression, 0) + 1;
  json topics = json::array();
  for (const auto& [id, channel] : reader.channels()) {
    const auto schema = reader.schemas().find(channel.schema_id);
    const std::uint64_t messages = counts.contains(id) ? counts.at(id) : 0;
    json topic = {{"topic", channel.topic},
                  {"type", schema == reader.schemas().end() ? "" : schema->second.name},
                  {"message_encoding", channel.message_encoding},
                  {"messages", messages},
                  {"rate_hz", duration_s > 0 ? messages / duration_s : 0.0}};
    if (auto found = missed.find(channel.topic); found != missed.end())
      topic["missed"] = missed_json(found->second);
    topics.push_back(std::move(topic));
  }
  json attachments = json::array();
  for (const log::AttachmentIndex& index : reader.attachment_indexes())
    attachments.push_back(
        {{"name", index.name}, {"media_type", index.media_type}, {"bytes", index.data_size}});
  json metadata = json::array();
  for (const log::MetadataIndex& index : reader.metadata_indexes()) metadata.push_back(index.name);
  std::error_code error;
  return {{"file", reader.file().string()},
          {"bytes", std::filesystem::file_size(reader.file(), error)},
          {"profile", reader.header().profile},
          {"library", reader.header().library},
          {"indexed", reader.used_summary()},
          {"messages", total},
          {"chunks", reader.chunk_indexes().size()},
          {"compression", compression},
          {"start_ns", first_ns},
          {"end_ns", last_ns},
          {"duration_s", duration_s},
          {"topics", topics},
          {"attachments", attachments},
          {"metadata", metadata}};
}

void print_info(const json& info) {
  fmt::print("file:        {} ({})\n", info["file"].get<std::string>(),
             size_text(info["bytes"].get<std::uint64_t>()));
  fmt::print("written by:  {} (profile {}){}\n", info["library"].get<std::string>(),
             info["profile"].get<std::string>(),
             info["indexed"].get<bool>() ? "" : "; no usable summary: read by a scan");
  std::string compression;
  for (const auto& [name, count] : info["compression"].items())
    compression += fmt::format("{}{} {}", compression.empty() ? "" : ", ", count.get<int>(), name);
  fmt::print("messages:    {} in {} chunks{}\n", info["messages"].get<std::uint64_t>(),
             info["chunks"].get<std::size_t>(),
             compression.empty() ? "" : fmt::format(" ({})", compression));
  if (info["messages"].get<std::uint64_t>() > 0) {
    fmt::print("start:       {}\n", utc(info["start_ns"].get<std::uint64_t>()));
    fmt::print("end:         {}\n", utc(info["end_ns"].get<std::uint64_t>()));
    fmt::print("duration:    {:.3f} s\n", info["duration_s"].get<double>());
  }
  fmt::print("topics:\n");
  for (const auto& topic : info["topics"]) {
    const std::string missed =
        topic.contains("missed") ? fmt::format("  missed {}", topic["missed"].dump()) : "";
    fmt::print("  {:<28} {:<36} {:>9} msgs {:>10.2f} Hz{}\n", topic["topic"].get<std::string>(),
               topic["type"].get<std::string>(), topic["messages"].get<std::uint64_t>(),
               topic["rate_hz"].get<double>(), missed);
  }
  for (const auto& attachment : info["attachments"])
    fmt::print("attachment:  {} ({}, {})\n", attachment["name"].get<std::string>(),
               attachment["media_type"].get<std::string>(),
               size_text(attachment["bytes"].get<std::uint64_t>()));
  // A recorder writes tidal.missed again whenever its counts change: one line per name.
  std::vector<std::pair<std::string, int>> metadata;
  for (const auto& name : info["metadata"]) {
    const auto same = [&](const auto& seen) { return seen.first == name.get<std::string>(); };
    if (auto found = std::find_if(metadata.begin(), metadata.end(), same); found != metadata.end())
      ++found->second;
    else
      metadata.emplace_back(name.get<std::string>(), 1);
  }
  for (const auto& [name, count] : metadata)
    fmt::print("metadata:    {}{}\n", name, count > 1 ? fmt::format(" ({} records)", count) : "");
}

void info(const std::string& file, bool as_json) {
  const log::Reader reader = open_log(file);
  const json value = info_json(reader);
  if (as_json) {
    fmt::print("{}\n", value.dump(-1, ' ', false, json::error_handler_t::replace));
  } else {
    print_info(value);
  }
}

// ---- check

void check(const std::string& file) {
  const log::CheckSummary ok = log::check(file);
  fmt::print(
      "{}: OK: {} messages, {} chunks, {} message indexes, {} summary records, every CRC "
      "checked ({})\n",
      file, ok.messages, ok.chunks, ok.message_indexes, ok.summary_records, size_text(ok.bytes));
}

// ---- recover

json report_json(const log::RecoveryReport& r) {
  json value = {{"input_bytes", r.input_bytes},
                {"output_bytes", r.output_bytes},
                {"kept_messages", r.kept_messages},
                {"kept_chunks", r.kept_chunks},
                {"kept_attachments", r.kept_attachments},
                {"kept_metadata", r.kept_metadata},
                {"lost_chunks", r.lost_chunks},
                {"lost_bytes", r.lost_bytes},
                {"lost_messages", r.lost_messages},
                {"lost_messages_uncounted", r.lost_messages_uncounted},
                {"data_section_complete", r.data_section_complete}};
  if (r.lost_start_ns) {
    value["lost_start_ns"] = *r.lost_start_ns;
    value["lost_end_ns"] = *r.lost_end_ns;
  }
  if (!r.first_fault.empty()) {
    value["first_fault"] = r.first_fault;
    value["first_fault_offset"] = r.first_fault_offset;
  }
  return value;
}

void print_report(const std::string& out, const log::RecoveryReport& r) {
  fmt::print("{}: kept {} messages in {} chunks, {} attachments, {} metadata records ({})\n", out,
             r.kept_messages, r.kept_chunks, r.kept_attachments, r.kept_metadata,
             size_text(r.output_bytes));
  if (r.lost_bytes == 0) {
    fmt::print("lost nothing that the file held{}\n",
               r.data_section_complete
                   ? ""
                   : " (it was not closed: what its writer still held, at most its open chunk, "
                     "never reached it)");
    return;
  }
  const std::string messages =
      r.lost_messages_uncounted
          ? (r.lost_messages > 0 ? fmt::format("at least {} messages", r.lost_messages)
                                 : std::string("messages that could not be counted"))
          : fmt::format("{} messages", r.lost_messages);
  fmt::print("lost {} chunks, {} bytes, {}{}\n", r.lost_chunks, r.lost_bytes, messages,
             r.lost_start_ns
                 ? fmt::format(", log times {} to {} ({:.3f} s)", utc(*r.lost_start_ns),
                               utc(*r.lost_end_ns), (*r.lost_end_ns - *r.lost_start_ns) * 1e-9)
                 : "");
  fmt::print("first fault at byte {}: {}\n", r.first_fault_offset, r.first_fault);
}

void recover(const std::string& in, const std::string& out, const std::string& compression,
             bool force, bool as_json) {
  std::error_code error;
  if (!force && std::filesystem::exists(out, error))
    throw BadUsage(
        fmt::format("{} exists; give another output file, or --force to replace it", out));
  log::RecoverOptions options;
  if (!compression.empty()) options.compression = log::compression_from_name(compression);
  const log::RecoveryReport report = log::recover(in, out, options);
  if (as_json) {
    fmt::print("{}\n", report_json(report).dump(-1, ' ', false, json::error_handler_t::replace));
  } else {
    print_report(out, report);
  }
}

// ---- cat

// The Tidal type of a channel's messages, if this build knows its schema exactly.
const msg::Descriptor* tidal_type(const log::MessageView& view) {
  if (view.schema == nullptr || view.schema->encoding != "ros2msg" ||
      view.channel->message_encoding != "cdr")
    return nullptr;
  const msg::Descriptor* type = msg::find_descriptor(view.schema->name);
  if (type == nullptr) return nullptr;
  const auto text = std::as_bytes(std::span(type->schema_text.data(), type->schema_text.size()));
  return std::ranges::equal(text, view.schema->data) ? type : nullptr;
}

// Room for every trailing element the CDR bytes could hold (each takes at least its
// primitive's size, or a byte).
std::size_t trailing_capacity(const msg::Descriptor& type, std::size_t cdr_bytes) {
  if (type.trailing == nullptr) return 0;
  const bool plain = type.trailing->primitive != msg::Primitive::String &&
                     type.trailing->primitive != msg::Primitive::Message;
  return cdr_bytes / (plain ? type.trailing->element_bytes : 1);
}

std::string hex(std::span<const std::byte> bytes) {
  std::string out(bytes.size() * 2, '0');
  static constexpr char kDigits[] = "0123456789abcdef";
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    out[2 * i] = kDigits[std::to_integer<unsigned>(bytes[i]) >> 4];
    out[2 * i + 1] = kDigits[std::to_integer<unsigned>(bytes[i]) & 15];
  }
  return out;
}

constexpr std::size_t kMaxDecodedBytes = std::size_t{1} << 30;

json message_json(const log::MessageView& view) {
  const log::Message& message = view.message;
  json line = {{"topic", view.channel->topic},
               {"type", view.schema ? view.schema->name : ""},
               {"sequence", message.sequence},
               {"log_time_ns", message.log_time_ns},
               {"publish_time_ns", message.publish_time_ns}};
  std::string problem = "this build of tidal does not know the schema";
  if (const msg::Descriptor* type = tidal_type(view)) {
    const std::size_t capacity = trailing_capacity(*type, message.data.size());
    if (type->bytes_with(capacity) <= kMaxDecodedBytes) {
      msg::Buffer buffer(*type, capacity);
      auto fault = msg::decode_cdr(*type, message.data, buffer.data());
      if (!fault) {
        line["message"] = msg::to_json(*type, buffer.data());
        return line;
      }
      problem = "the CDR does not decode: " + *fault;
    } else {
      problem = "too large to decode";
    }
  }
  line["undecoded"] = problem;
  line["bytes"] = message.data.size();
  line["hex"] = hex(message.data);
  return line;
}

void cat(const std::string& file, const std::vector<std::string>& topics) {
  const log::Reader reader = open_log(file);
  for (const std::string& topic : topics) {
    bool found = false;
    for (const auto& [id, channel] : reader.channels()) found = found || channel.topic == topic;
    if (!found)
      throw Failure(fmt::format("{}: no topic {} in the log; `tidal log info {}` lists them", file,
                                topic, file));
  }
  auto cursor = reader.messages({.topics = topics});
  while (auto view = cursor.next()) {
    if (program::stdout_reader_gone()) return;
    fmt::print("{}\n", message_json(*view).dump(-1, ' ', false, json::error_handler_t::replace));
  }
}

// ---- the verbs

void add_log_commands(CLI::App& app) {
  CLI::App* log = app.add_subcommand("log", "Inspect, check, recover and print MCAP logs");
  log->require_subcommand(1);

  auto* info_cmd = log->add_subcommand(
      "info", "Topics, types, counts, rates, duration, compression and missed counts of a log");
  static std::string info_file;
  static bool info_as_json = false;
  info_cmd->add_option("FILE", info_file, "An MCAP log")->required();
  info_cmd->add_flag("--json", info_as_json, "One JSON object");
  info_cmd->callback([] { info(info_file, info_as_json); });

  auto* check_cmd = log->add_subcommand(
      "check", "Verify every CRC, index and summary record of a log; exit 1 at the first fault");
  static std::string check_file;
  check_cmd->add_option("FILE", check_file, "An MCAP log")->required();
  check_cmd->callback([] { check(check_file); });

  auto* recover_cmd = log->add_subcommand(
      "recover",
      "Rebuild a complete, indexed log from a cut or damaged one, keeping every "
      "sound chunk; says what was lost");
  static std::string recover_in, recover_out, recover_compression;
  static bool recover_force = false, recover_as_json = false;
  recover_cmd->add_option("IN", recover_in, "The damaged log")->required();
  recover_cmd->add_option("OUT", recover_out, "The log to write")->required();
  recover_cmd
      ->add_option("--compression", recover_compression,
                   "Chunk compression of OUT: zstd, lz4 or none (default: IN's)")
      ->check(CLI::IsMember({"zstd", "lz4", "none"}));
  recover_cmd->add_flag("--force", recover_force, "Replace OUT if it exists");
  recover_cmd->add_flag("--json", recover_as_json, "The report as one JSON object");
  recover_cmd->callback([] {
    recover(recover_in, recover_out, recover_compression, recover_force, recover_as_json);
  });

  auto* cat_cmd = log->add_subcommand(
      "cat", "Print messages as JSON lines, decoded with their schema (unknown ones as hex)");
  static std::string cat_file;
  static std::vector<std::string> cat_topics;
  cat_cmd->add_option("FILE", cat_file, "An MCAP log")->required();
  cat_cmd->add_option("--topics", cat_topics, "Only these topics (default: all)")->delimiter(',');
  cat_cmd->callback([] { cat(cat_file, cat_topics); });
}

const Verb log_verb{"log", add_log_commands};

}  // namespace
}  // namespace tidal::cli
