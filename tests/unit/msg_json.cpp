// JSON conversion of messages (libs/msg/json.hpp): exact values, field order, round trips,
// and errors that name the key path.
#include "msg/json.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "msg/all.hpp"
#include "msg/buffer.hpp"
#include "msg/cdr.hpp"
#include "test_msgs/all.hpp"

namespace {

using namespace tidal::msg;

template <Message T>
std::optional<std::string> read_into(T& message, std::string_view json) {
  return from_json(T::descriptor(), Json::parse(json), &message);
}

TEST(Json, WritesFieldsInDeclarationOrder) {
  SurrogateSample sample;
  sample.header = {.stamp_ns = 1, .seq = 2};
  sample.volume_ml = 1.5;
  sample.flow_ml_s = -0.25;
  sample.raw = 3;
  sample.quality = SurrogateSample::QUALITY_STALE;
  sample.source = "sim";
  EXPECT_EQ(to_json(sample).dump(),
            R"({"header":{"stamp_ns":1,"seq":2},"volume_ml":1.5,"flow_ml_s":-0.25,"raw":3.0,)"
            R"("quality":1,"source":"sim"})");
}

TEST(Json, KeepsIntegerExtremesAndFloatsExact) {
  const test::Primitives primitives;
  const std::string text = to_json(primitives).dump();
  EXPECT_NE(text.find(R"("huge":-9223372036854775808)"), std::string::npos) << text;
  EXPECT_NE(text.find(R"("huge_unsigned":18446744073709551615)"), std::string::npos) << text;
  EXPECT_NE(text.find(R"("letter":65)"), std::string::npos) << text;
  EXPECT_NE(text.find(R"("label":"it's # not a comment")"), std::string::npos) << text;

  test::Primitives read;
  read.huge = 0;
  read.huge_unsigned = 0;
  read.ratio = 0;
  ASSERT_EQ(read_into(read, text), std::nullopt);
  EXPECT_EQ(read.huge, INT64_MIN);
  EXPECT_EQ(read.huge_unsigned, UINT64_MAX);
  EXPECT_EQ(encode_cdr(read), encode_cdr(primitives));

  test::Primitives awkward;
  awkward.ratio = 0.1f;      // not a double: must print so that it reads back as the same float
  awkward.precise = 1e-310;  // subnormal
  test::Primitives back;
  ASSERT_EQ(read_into(back, to_json(awkward).dump()), std::nullopt);
  EXPECT_EQ(back.ratio, 0.1f);
  EXPECT_EQ(back.precise, 1e-310);
}

TEST(Json, RoundTripsArraysNestedMessagesAndTrailingElements) {
  Buffer source(test::Arrays::descriptor(), 4);
  auto& arrays = source.as<test::Arrays>();
  arrays.readings.push_back(2.5);
  arrays.counters.push_back(-7);
  arrays.tags.push_back({});
  arrays.tags[0] = "x";
  arrays.corners[1].x_mm = 9.75;
  arrays.path.push_back({});
  arrays.path[0].id = 3;
  ASSERT_TRUE(arrays.samples.resize(3));
  arrays.samples[2] = -1.25f;

  const Json json = to_json(arrays);
  EXPECT_EQ(json["samples"].dump(), "[0.0,0.0,-1.25]");
  EXPECT_EQ(json["names"].dump(), R"(["a","b,c"])");
  EXPECT_EQ(json["path"].dump(), R"([{"id":3,"x_mm":0.0,"weight":7}])");

  Buffer target(test::Arrays::descriptor(), 4);
  ASSERT_EQ(from_json(test::Arrays::descriptor(), json, target.data()), std::nullopt);
  EXPECT_EQ(encode_cdr(target.as<test::Arrays>()), encode_cdr(arrays));
}

TEST(Json, KeepsTheValuesOfMissingKeys) {
  test::Primitives primitives;
  ASSERT_EQ(read_into(primitives, R"({"flag": false, "label": "new"})"), std::nullopt);
  EXPECT_FALSE(primitives.flag);
  EXPECT_EQ(primitives.label, "new");
  EXPECT_EQ(primitives.small_unsigned, 200);  // the .msg default
}

TEST(Json, WritesNanAsNullAndReadsNullAsNan) {
  SurrogateSample sample;
  sample.volume_ml = std::nan("");
  const auto text = to_json(sample).dump();
  EXPECT_NE(text.find(R"("volume_ml":null)"), std::string::npos);
  SurrogateSample back;
  ASSERT_EQ(read_into(back, text), std::nullopt);
  EXPECT_TRUE(std::isnan(back.volume_ml));
}

TEST(JsonErrors, NameTheKeyPathAndWhatIsWrong) {
  SurrogateSample sample;
  EXPECT_EQ(read_into(sample, R"({"header": {"stamp_ns": "1"}})"),
            "header.stamp_ns: expected an unsigned integer");
  EXPECT_EQ(read_into(sample, R"({"headr": {}})"),
            "headr: no such field in SurrogateSample (it has header, volume_ml, flow_ml_s, raw, "
            "quality, source)");
  EXPECT_EQ(read_into(sample, R"({"header": {"stamp": 1}})"),
            "header.stamp: no such field in Header (it has stamp_ns, seq)");
  EXPECT_EQ(read_into(sample, R"({"header": 5})"), "header: expected an object");
  EXPECT_EQ(read_into(sample, R"({"quality": 1.0})"), "quality: expected an unsigned integer");
  EXPECT_EQ(read_into(sample, R"({"quality": -1})"), "quality: expected an unsigned integer");
  EXPECT_EQ(read_into(sample, R"({"quality": 4294967296})"),
            "quality: 4294967296 is out of range for uint32");
  EXPECT_EQ(read_into(sample, R"({"volume_ml": "1.5"})"),
            "volume_ml: expected a number (or null for NaN)");
  EXPECT_EQ(read_into(sample, R"({"source": 5})"), "source: expected a string");
  EXPECT_EQ(read_into(sample, R"({"source": "0123456789012345678901234567890123"})"),
            "source: string of 34 bytes exceeds string<=32");
  EXPECT_EQ(from_json(SurrogateSample::descriptor(), Json::array(), &sample),
            "expected a JSON object for SurrogateSample");
}

TEST(JsonErrors, CheckRangesOfEveryKind) {
  test::Primitives primitives;
  EXPECT_EQ(read_into(primitives, R"({"small": 200})"), "small: 200 is out of range for int8");
  EXPECT_EQ(read_into(primitives, R"({"huge": 9223372036854775808})"),
            "huge: 9223372036854775808 is out of range for int64");
  EXPECT_EQ(read_into(primitives, R"({"raw_byte": 256})"),
            "raw_byte: 256 is out of range for byte");
  EXPECT_EQ(read_into(primitives, R"({"ratio": 1e39})"),
            "ratio: 1e+39 is out of range for float32");
  EXPECT_EQ(read_into(primitives, R"({"flag": 1})"), "flag: expected true or false");
  EXPECT_EQ(read_into(primitives, R"({"large": 1.5})"), "large: expected an integer");
}

TEST(JsonErrors, CheckArrayShapesAndBounds) {
  Buffer buffer(test::Arrays::descriptor(), 2);
  auto read = [&](std::string_view json) {
    return from_json(test::Arrays::descriptor(), Json::parse(json), buffer.data());
  };
  EXPECT_EQ(read(R"({"switches": [true]})"), "switches: expected 3 elements, got 1");
  EXPECT_EQ(read(R"({"switches": true})"), "switches: expected an array");
  EXPECT_EQ(read(R"({"switches": [true, 0, false]})"), "switches[1]: expected true or false");
  EXPECT_EQ(read(R"({"octets": [1, 2, 3, 4, 5, 6, 7, 8, 9]})"),
            "octets: 9 elements exceed the bound of 8");
  EXPECT_EQ(read(R"({"samples": [1, 2, 3]})"),
            "samples: 3 elements exceed the trailing capacity of 2");
  EXPECT_EQ(read(R"({"corners": [1, 2]})"), "corners[0]: expected an object");
  EXPECT_EQ(read(R"({"corners": [{"id": 1}, {"idd": 2}]})"),
            "corners[1].idd: no such field in Point (it has id, x_mm, weight)");
  EXPECT_EQ(read(R"({"path": [{"weight": 40000}]})"),
            "path[0].weight: 40000 is out of range for int16");
  EXPECT_EQ(read(R"({"tags": ["ok", "toolong"]})"), "tags[1]: string of 7 bytes exceeds string<=5");
}

}  // namespace
