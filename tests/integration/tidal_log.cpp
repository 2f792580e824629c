// `tidal log info | check | recover | cat` as a user runs them: real processes, exit codes,
// output; and every verb given bad files.
#include <gtest/gtest.h>

#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "log/writer.hpp"
#include "msg/cdr.hpp"
#include "msg/surrogate_sample.hpp"
#include "support/child_process.hpp"
#include "support/log_files.hpp"
#include "support/scratch_folder.hpp"

namespace tidal {
namespace {

using testing::contains;
using testing::read_log_bytes;
using testing::record_places;
using testing::Result;
using testing::tidal;
using testing::write_log_bytes;
using TidalLog = testing::ScratchFolder;

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// A log of 100 surrogate samples at 100 Hz and 10 blobs of an unknown schema, with the
// recorder's missed counts.
void write_station_log(const std::filesystem::path& file) {
  log::Writer writer(file, {.chunk_bytes = 1024});
  const auto surrogate =
      writer.add_channel("/breathing/surrogate", msg::SurrogateSample::descriptor());
  const auto blob = writer.add_channel(
      "/blob", writer.add_schema("other/msg/Blob", "ros2msg", std::as_bytes(std::span("x", 1))),
      "cdr");
  const std::uint64_t start_ns = 1'700'000'000'000'000'000;
  for (std::uint32_t i = 0; i < 100; ++i) {
    msg::SurrogateSample sample;
    sample.volume_ml = 100 + i;
    sample.header.seq = i;
    const std::uint64_t time_ns = start_ns + i * 10'000'000ull;
    writer.write({surrogate, i, time_ns, time_ns, msg::encode_cdr(sample)});
    if (i % 10 == 0) {
      const std::byte bytes[] = {std::byte{0xab}, std::byte{0x01}};
      writer.write({blob, i / 10, time_ns, time_ns, bytes});
    }
  }
  writer.write_metadata({"tidal.missed", {{"/breathing/surrogate", "4"}, {"/blob", "0"}}});
  writer.close();
}

TEST_F(TidalLog, InfoListsTopicsCountsRatesAndMissedCounts) {
  write_station_log(file("run.mcap"));
  const Result json = tidal({"log", "info", path("run.mcap"), "--json"});
  ASSERT_EQ(json.exit_code, 0) << json.output;
  const auto info = nlohmann::json::parse(json.output);
  EXPECT_EQ(info["messages"], 110);
  EXPECT_EQ(info["compression"]["zstd"], info["chunks"]);
  EXPECT_DOUBLE_EQ(info["duration_s"].get<double>(), 0.99);
  ASSERT_EQ(info["topics"].size(), 2u);
  EXPECT_EQ(info["topics"][0]["topic"], "/breathing/surrogate");
  EXPECT_EQ(info["topics"][0]["type"], "tidal_msgs/msg/SurrogateSample");
  EXPECT_EQ(info["topics"][0]["messages"], 100);
  EXPECT_NEAR(info["topics"][0]["rate_hz"].get<double>(), 100 / 0.99, 1e-9);
  EXPECT_EQ(info["topics"][0]["missed"], 4);
  EXPECT_EQ(info["topics"][1]["missed"], 0);

  const Result text = tidal({"log", "info", path("run.mcap")});
  ASSERT_EQ(text.exit_code, 0) << text.output;
  EXPECT_TRUE(contains(text.output, "messages:    110 in ")) << text.output;
  EXPECT_TRUE(contains(text.output, "missed 4")) << text.output;
  EXPECT_TRUE(contains(text.output, "duration:    0.990 s")) << text.output;
}

TEST_F(TidalLog, CatDecodesKnownTypesAndShowsOthersAsHex) {
  write_station_log(file("run.mcap"));
  const Result all = tidal({"log", "cat", path("run.mcap")});
  ASSERT_EQ(all.exit_code, 0) << all.output;
  EXPECT_EQ(lines_of(all.output).size(), 110u);

  const Result surrogate =
      tidal({"log", "cat", path("run.mcap"), "--topics", "/breathing/surrogate"});
  ASSERT_EQ(surrogate.exit_code, 0) << surrogate.output;
  const auto lines = lines_of(surrogate.output);
  ASSERT_EQ(lines.size(), 100u);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const auto line = nlohmann::json::parse(lines[i]);
    EXPECT_EQ(line["topic"], "/breathing/surrogate");
    EXPECT_EQ(line["sequence"], i);
    EXPECT_EQ(line["message"]["volume_ml"], 100.0 + i);
    EXPECT_EQ(line["message"]["header"]["seq"], i);
  }
  const Result blob = tidal({"log", "cat", path("run.mcap"), "--topics", "/blob"});
  ASSERT_EQ(blob.exit_code, 0) << blob.output;
  const auto first = nlohmann::json::parse(lines_of(blob.output).at(0));
  EXPECT_EQ(first["type"], "other/msg/Blob");
  EXPECT_EQ(first["bytes"], 2);
  EXPECT_EQ(first["hex"], "ab01");
  EXPECT_FALSE(first.contains("message"));

  const Result unknown = tidal({"log", "cat", path("run.mcap"), "--topics", "/nope"});
  EXPECT_EQ(unknown.exit_code, 1);
  EXPECT_TRUE(contains(unknown.output, "no topic /nope in the log")) << unknown.output;
}

TEST_F(TidalLog, CheckPassesASoundLogAndRecoverRebuildsACutOne) {
  write_station_log(file("run.mcap"));
  const Result ok = tidal({"log", "check", path("run.mcap")});
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_EQ(lines_of(ok.output).size(), 1u);
  EXPECT_TRUE(ok.output.starts_with(path("run.mcap") + ": OK: 110 messages, ")) << ok.output;

  const auto bytes = read_log_bytes(file("run.mcap"));
  const auto chunks = testing::chunks_of(record_places(file("run.mcap")));
  const std::uint64_t cut = chunks[2].offset + 100;  // inside the third chunk
  write_log_bytes(file("cut.mcap"), std::span(bytes).first(cut));
  const Result refused = tidal({"log", "check", path("cut.mcap")});
  EXPECT_EQ(refused.exit_code, 1);
  const Result recovered = tidal({"log", "recover", path("cut.mcap"), path("fixed.mcap")});
  ASSERT_EQ(recovered.exit_code, 0) << recovered.output;
  const std::size_t kept = chunks[0].messages.size() + chunks[1].messages.size();
  EXPECT_TRUE(contains(recovered.output, "kept " + std::to_string(kept) + " messages in 2 chunks"))
      << recovered.output;
  EXPECT_TRUE(contains(recovered.output,
                       "lost 1 chunks, " + std::to_string(cut - chunks[2].offset) + " bytes"))
      << recovered.output;
  EXPECT_EQ(tidal({"log", "check", path("fixed.mcap")}).exit_code, 0);

  const Result again = tidal({"log", "recover", path("cut.mcap"), path("fixed.mcap")});
  EXPECT_EQ(again.exit_code, 2) << "an existing output is kept without --force";
  EXPECT_TRUE(contains(again.output, "--force")) << again.output;
  EXPECT_EQ(tidal({"log", "recover", path("cut.mcap"), path("fixed.mcap"), "--force"}).exit_code,
            0);
}

// Every verb, given every kind of bad file: exit 1 and one line naming the file, or (recover,
// and info for damage only its summary would show) a result.
TEST_F(TidalLog, EveryVerbNamesTheFileAndTheFaultOfABadFile) {
  write_station_log(file("run.mcap"));
  const auto bytes = read_log_bytes(file("run.mcap"));
  const auto places = record_places(file("run.mcap"));
  const auto chunks = testing::chunks_of(places);
  write_log_bytes(file("truncated.mcap"), std::span(bytes).first(bytes.size() / 2));
  auto flipped = bytes;
  flipped[chunks[1].offset + chunks[1].length - 10] ^= std::byte{0x20};
  write_log_bytes(file("flipped-chunk.mcap"), flipped);
  flipped = bytes;
  for (const auto& place : places)
    if (place.opcode == log::Opcode::Statistics) flipped[place.offset + 10] ^= std::byte{0x02};
  write_log_bytes(file("flipped-summary.mcap"), flipped);
  write_log_bytes(file("empty.mcap"), {});
  auto wrong_magic = bytes;
  wrong_magic[1] = std::byte{'X'};
  write_log_bytes(file("wrong-magic.mcap"), wrong_magic);
  std::filesystem::create_directory(file("folder.mcap"));

  struct Case {
    std::string name;
    std::string fault;  // in the error line
  };
  const std::vector<Case> bad = {
      {"truncated.mcap", "at byte "},
      {"flipped-summary.mcap", "summary CRC mismatch"},
      {"empty.mcap", "empty file"},
      {"wrong-magic.mcap", "MCAP magic"},
      {"missing.mcap", "No such file"},
      {"folder.mcap", "directory"},
      {"flipped-chunk.mcap", "at byte " + std::to_string(chunks[1].offset)}};
  for (const std::string verb : {"info", "check", "cat", "recover"}) {
    for (const Case& c : bad) {
      SCOPED_TRACE(verb + " " + c.name);
      std::vector<std::string> args = {"log", verb, path(c.name)};
      if (std::string(verb) == "recover") args.push_back(path("out-" + c.name));
      const Result result = tidal(args);
      const bool repairable = c.name == "truncated.mcap" || c.name.starts_with("flipped");
      if ((verb == std::string("recover") && repairable) ||
          (verb == std::string("info") && c.name == "flipped-chunk.mcap")) {
        EXPECT_EQ(result.exit_code, 0) << result.output;  // recovered; info reads no chunk
        continue;
      }
      EXPECT_EQ(result.exit_code, 1) << result.output;
      // cat prints the messages before the damage (on stdout, which comes after stderr here)
      std::vector<std::string> errors;
      for (const std::string& line : lines_of(result.output))
        if (!line.starts_with("{")) errors.push_back(line);
      ASSERT_EQ(errors.size(), 1u) << result.output;
      EXPECT_TRUE(errors[0].starts_with("tidal: " + path(c.name) + ": ")) << result.output;
      EXPECT_TRUE(contains(errors[0], c.fault)) << result.output;
    }
  }
  EXPECT_FALSE(std::filesystem::exists(file("out-empty.mcap")));
}

}  // namespace
}  // namespace tidal
