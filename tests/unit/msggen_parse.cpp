// The .msg parser and package checks of tidal-msggen, and the schema text it derives.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "emit.hpp"
#include "parse.hpp"

namespace {

using namespace tidal::msggen;
using tidal::msg::Primitive;
using tidal::msg::Shape;

// The diagnostics of one file, as tidal-msggen prints them.
std::vector<std::string> errors_of(std::string_view text, std::string name = "Sample") {
  std::vector<Diagnostic> errors;
  parse_message(name, name + ".msg", text, errors);
  std::vector<std::string> lines;
  for (const auto& error : errors) lines.push_back(error.str());
  return lines;
}

std::string only_error(std::string_view text) {
  const auto errors = errors_of(text);
  EXPECT_EQ(errors.size(), 1u) << ::testing::PrintToString(errors);
  return errors.empty() ? "" : errors.front();
}

std::vector<std::string> package_errors(std::vector<std::pair<std::string, std::string>> files) {
  std::vector<MessageSpec> messages;
  std::vector<Diagnostic> errors;
  for (const auto& [name, text] : files)
    messages.push_back(parse_message(name, name + ".msg", text, errors));
  check_package(messages, "tidal_msgs", errors);
  std::vector<std::string> lines;
  for (const auto& error : errors) lines.push_back(error.str());
  return lines;
}

TEST(MsggenParse, ReadsEveryKindOfDeclaration) {
  std::vector<Diagnostic> errors;
  const auto spec = parse_message("Sample", "Sample.msg",
                                  "# What a sample is.\n"
                                  "# Second line.\n"
                                  "\n"
                                  "Header header\n"
                                  "string<=8 name \"a # b\"  # trailing comment\n"
                                  "float64[3] position_mm [1, 2.5, -3e2]\n"
                                  "uint8[<=4] levels\n"
                                  "uint32 LIMIT = 0x10\n"
                                  "tidal_msgs/msg/Point[] points\n",
                                  errors);
  ASSERT_TRUE(errors.empty()) << errors.front().str();
  EXPECT_EQ(spec.comment, "What a sample is.\nSecond line.");
  ASSERT_EQ(spec.declarations.size(), 6u);

  const auto& header = spec.declarations[0];
  EXPECT_EQ(header.type.primitive, Primitive::Message);
  EXPECT_EQ(header.type.message, "Header");
  EXPECT_EQ(header.type.package, "");

  const auto& name = spec.declarations[1];
  EXPECT_EQ(name.type.primitive, Primitive::String);
  EXPECT_EQ(name.type.string_capacity, 8u);
  EXPECT_EQ(name.value_text, "\"a # b\"");
  EXPECT_EQ(std::get<std::string>(name.values.at(0)), "a # b");
  EXPECT_EQ(name.comment, "trailing comment");

  const auto& position = spec.declarations[2];
  EXPECT_EQ(position.type.shape, Shape::Fixed);
  EXPECT_EQ(position.type.count, 3u);
  EXPECT_EQ(position.value_text, "[1, 2.5, -3e2]");
  EXPECT_EQ(position.values.size(), 3u);

  EXPECT_EQ(spec.declarations[3].type.shape, Shape::Bounded);
  EXPECT_EQ(spec.declarations[3].type.count, 4u);

  const auto& limit = spec.declarations[4];
  EXPECT_EQ(limit.kind, Declaration::Kind::Constant);
  EXPECT_EQ(std::get<std::uint64_t>(limit.values.at(0)), 16u);
  EXPECT_EQ(limit.value_text, "0x10");

  const auto& points = spec.declarations[5];
  EXPECT_EQ(points.type.shape, Shape::Trailing);
  EXPECT_EQ(points.type.package, "tidal_msgs");
  EXPECT_EQ(points.type.message, "Point");
  EXPECT_TRUE(spec.has_trailing());
}

TEST(MsggenParse, KeepsIntegerExtremesExact) {
  std::vector<Diagnostic> errors;
  const auto spec = parse_message("Sample", "Sample.msg",
                                  "int64 low -9223372036854775808\n"
                                  "uint64 high 18446744073709551615\n"
                                  "int8 SMALL=-128\n",
                                  errors);
  ASSERT_TRUE(errors.empty());
  EXPECT_EQ(std::get<std::int64_t>(spec.declarations[0].values[0]), INT64_MIN);
  EXPECT_EQ(std::get<std::uint64_t>(spec.declarations[1].values[0]), UINT64_MAX);
  EXPECT_EQ(std::get<std::int64_t>(spec.declarations[2].values[0]), -128);
}

TEST(MsggenParse, RejectsUnboundedStringsBecauseMessagesLiveInSharedMemory) {
  EXPECT_EQ(only_error("uint32 a\nstring name\n"),
            "Sample.msg:2: error: field `name`: messages live in shared memory, so strings need a "
            "bound: `string<=N`");
  EXPECT_EQ(only_error("string[<=3] names\n"),
            "Sample.msg:1: error: field `names`: messages live in shared memory, so strings need a "
            "bound: `string<=N`");
}

TEST(MsggenParse, AllowsAnUnboundedArrayOnlyAsTheLastField) {
  EXPECT_TRUE(errors_of("uint32 a\nfloat32[] data\nuint32 AFTER=1\n").empty());
  EXPECT_EQ(only_error("float32[] data\nuint32 b\n"),
            "Sample.msg:1: error: unbounded array `data` must be the last field: its elements are "
            "stored after the message (use T[N] or T[<=N] elsewhere)");
}

TEST(MsggenParse, ReportsEveryBadLineWithItsNumber) {
  const auto errors = errors_of(
      "# comment\n"
      "flaot64 x\n"
      "uint8 level 256\n"
      "int8 low -129\n"
      "uint32 y\n"
      "uint32 y\n"
      "float64\n"
      "uint32 Bad_Name\n"
      "uint32 lower=1\n"
      "bool on maybe\n"
      "float32[2] pair [1.0]\n"
      "uint8[<=1] few [1, 2]\n"
      "string<=2 tiny \"abc\"\n"
      "int32 class\n"
      "float32 big 1e39\n"
      "uint32[0] none\n"
      "string<=0 nothing\n"
      "uint32<=3 odd\n"
      "wstring w\n"
      "Header h 1\n"
      "uint32 C=\n"
      "uint32[2] ARRAY=[1, 2]\n"
      "float64 f 1.0.0\n"
      "string<=3 s \"open\n");
  const std::vector<std::string> expected = {
      "Sample.msg:2: error: unknown type `flaot64`",
      "Sample.msg:3: error: 256 is out of range for uint8",
      "Sample.msg:4: error: -129 is out of range for int8",
      "Sample.msg:6: error: `y` is already declared on line 5",
      "Sample.msg:7: error: expected `TYPE name`, found `float64`",
      "Sample.msg:8: error: field `Bad_Name` must be named in lower_snake_case (a-z, 0-9, single "
      "'_')",
      "Sample.msg:9: error: constant `lower` must be named in UPPER_SNAKE_CASE",
      "Sample.msg:10: error: `maybe` is not a bool (true, false, True, False, 1 or 0)",
      "Sample.msg:11: error: default of `pair` has 1 elements, needs 2",
      "Sample.msg:12: error: default of `few` has 2 elements, at most 1 fit",
      "Sample.msg:13: error: string of 3 bytes does not fit string<=2",
      "Sample.msg:14: error: field `class` is a reserved word in C++; choose another name",
      "Sample.msg:15: error: 1e39 is out of range for float32",
      "Sample.msg:16: error: array size in `uint32[0]` must be a positive integer",
      "Sample.msg:17: error: string bound in `string<=0` must be a positive integer",
      "Sample.msg:18: error: only strings take a bound (`string<=N`), not `uint32<=3`",
      "Sample.msg:19: error: `wstring` is not supported by Tidal messages",
      "Sample.msg:20: error: nested messages take no default value",
      "Sample.msg:21: error: constant `C` has no value",
      "Sample.msg:22: error: constant `ARRAY` must have a primitive or string type",
      "Sample.msg:23: error: `1.0.0` is not a decimal number",
      "Sample.msg:24: error: string \"open has no closing \"",
  };
  EXPECT_EQ(errors, expected);
}

TEST(MsggenParse, RejectsAMessageWithoutFields) {
  EXPECT_EQ(only_error("# only constants\nuint8 A=1\n"),
            "Sample.msg:1: error: Sample has no fields; a message needs at least one");
}

TEST(MsggenParse, DecodesEscapesInStringValues) {
  std::vector<Diagnostic> errors;
  const auto spec = parse_message("Sample", "Sample.msg",
                                  "string A=\"tab\\there \\\"q\\\" \\x41\\101\"\n"
                                  "string B='it''s'\n"
                                  "string C=plain text  # comment\n"
                                  "uint8 x\n",
                                  errors);
  ASSERT_EQ(errors.size(), 1u);  // B: a quote inside must be escaped
  EXPECT_EQ(errors[0].str(), "Sample.msg:2: error: unescaped ' inside string 'it''s'");
  EXPECT_EQ(std::get<std::string>(spec.declarations[0].values[0]), "tab\there \"q\" AA");
  EXPECT_EQ(std::get<std::string>(spec.declarations[1].values[0]), "plain text");
}

TEST(MsggenPackage, ResolvesNestedTypesInTheSamePackageOnly) {
  EXPECT_TRUE(
      package_errors({{"Header", "uint64 stamp_ns\n"},
                      {"Sample", "Header a\ntidal_msgs/Header b\ntidal_msgs/msg/Header c\n"}})
          .empty());
  EXPECT_EQ(package_errors({{"Sample", "uint8 x\nMissing m\n"}}),
            std::vector<std::string>{
                "Sample.msg:2: error: unknown type `Missing` (no Missing.msg in this package)"});
  EXPECT_EQ(package_errors({{"Sample", "geometry_msgs/Point p\n"}}),
            std::vector<std::string>{"Sample.msg:1: error: unknown package `geometry_msgs` in "
                                     "`geometry_msgs/Point`: only tidal_msgs messages are "
                                     "available"});
}

TEST(MsggenPackage, RejectsATypeWithATrailingArrayAsAField) {
  EXPECT_EQ(package_errors({{"Volume", "float32[] data\n"}, {"Sample", "uint8 x\nVolume v\n"}}),
            std::vector<std::string>{"Sample.msg:2: error: `Volume` ends in an unbounded array, so "
                                     "it cannot be a field of another message"});
}

TEST(MsggenPackage, RejectsMessagesThatContainThemselves) {
  EXPECT_EQ(package_errors({{"A", "uint8 x\nB b\n"}, {"B", "A[2] a\n"}}),
            std::vector<std::string>{
                "A.msg:2: error: A contains itself (A -> B -> A), so it would have no finite "
                "size"});
  EXPECT_EQ(package_errors({{"Sample", "Sample[<=2] children\n"}}),
            std::vector<std::string>{"Sample.msg:1: error: Sample contains itself (Sample -> "
                                     "Sample), so it would have no finite size"});
}

TEST(MsggenPackage, RejectsNamesThatCollideWithLibraryHeaders) {
  EXPECT_EQ(package_errors({{"Types", "uint8 x\n"}}),
            std::vector<std::string>{"Types.msg:1: error: message name `Types` would generate "
                                     "types.hpp, which libs/msg already has; choose another name"});
  EXPECT_EQ(package_errors({{"Buffer", "uint8 x\n"}}),
            std::vector<std::string>{"Buffer.msg:1: error: message name `Buffer` is taken by "
                                     "libs/msg (msg::Buffer); choose another name"});
  EXPECT_EQ(package_errors({{"lower", "uint8 x\n"}}),
            std::vector<std::string>{
                "lower.msg:1: error: message name `lower` (the file name) must be CamelCase"});
}

TEST(MsggenNames, UsesTheRosidlFileNameRule) {
  EXPECT_EQ(snake_case("SurrogateSample"), "surrogate_sample");
  EXPECT_EQ(snake_case("Header"), "header");
  EXPECT_EQ(snake_case("HTTPRequest"), "http_request");
  EXPECT_EQ(snake_case("Point3D"), "point3_d");
}

TEST(MsggenSchema, WritesFieldsThenEachDependencyOnceDepthFirst) {
  std::vector<Diagnostic> errors;
  std::vector<MessageSpec> messages;
  messages.push_back(parse_message("Header", "Header.msg", "uint64 stamp_ns  # when\n", errors));
  messages.push_back(
      parse_message("Entry", "Entry.msg", "Header header\nstring<=4 name\n", errors));
  messages.push_back(parse_message("Status", "Status.msg",
                                   "# The status.\n"
                                   "Header header\n"
                                   "\n"
                                   "Entry[<=2] entries   # comment dropped\n"
                                   "uint8  STATE_OK = 1\n"
                                   "float64[2]   gains [1.5,  2]\n",
                                   errors));
  check_package(messages, "tidal_msgs", errors);
  ASSERT_TRUE(errors.empty());
  const std::string separator(80, '=');
  EXPECT_EQ(schema_text(messages[2], messages, "tidal_msgs"),
            "tidal_msgs/Header header\n"
            "tidal_msgs/Entry[<=2] entries\n"
            "uint8 STATE_OK=1\n"
            "float64[2] gains [1.5, 2]\n" +
                separator +
                "\n"
                "MSG: tidal_msgs/Header\n"
                "uint64 stamp_ns\n" +
                separator +
                "\n"
                "MSG: tidal_msgs/Entry\n"
                "tidal_msgs/Header header\n"
                "string<=4 name\n");
}

TEST(MsggenEmit, KeepsABackslashCommentFromSwallowingTheNextLine) {
  std::vector<Diagnostic> errors;
  std::vector<MessageSpec> messages;
  messages.push_back(
      parse_message("Path", "Path.msg", "uint8 drive  # like C:\\\nuint8 next\n", errors));
  ASSERT_TRUE(errors.empty());
  const auto files = generate(messages, Options{});
  ASSERT_EQ(files.front().name, "path.hpp");
  EXPECT_NE(files.front().content.find("std::uint8_t drive = {};  // like C:\n"), std::string::npos)
      << files.front().content;
}

}  // namespace
