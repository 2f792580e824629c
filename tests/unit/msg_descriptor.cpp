// Generated message types and their descriptors (libs/msg/descriptor.hpp, tidal-msggen).
#include "msg/descriptor.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstddef>

#include "msg/all.hpp"
#include "test_msgs/all.hpp"

namespace {

using namespace tidal::msg;

TEST(Descriptor, HashesItsSchemaTextWithFnv1a) {
  EXPECT_EQ(fnv1a_64(""), 0xcbf29ce484222325u);
  EXPECT_EQ(fnv1a_64("a"), 0xaf63dc4c8601ec8cu);  // the published FNV-1a test vector
  for (const auto types : {all_descriptors(), test::all_descriptors()})
    for (const Descriptor* type : types)
      EXPECT_EQ(type->schema_hash, fnv1a_64(type->schema_text)) << type->name;
}

TEST(Descriptor, WritesTheRos2SchemaWithFullNamesAndDependencies) {
  EXPECT_EQ(SurrogateSample::descriptor().schema_text,
            "tidal_msgs/Header header\n"
            "float64 volume_ml\n"
            "float64 flow_ml_s\n"
            "float64 raw\n"
            "uint32 quality\n"
            "uint32 QUALITY_STALE=1\n"
            "uint32 QUALITY_OUT_OF_RANGE=2\n"
            "uint32 QUALITY_DEVICE_ERROR=4\n"
            "uint32 QUALITY_DRIFT_CORRECTED=8\n"
            "string<=32 source\n"
            "================================================================================\n"
            "MSG: tidal_msgs/Header\n"
            "uint64 stamp_ns\n"
            "uint64 seq\n");
  EXPECT_EQ(SurrogateSample::descriptor().type_name, "tidal_msgs/msg/SurrogateSample");
}

TEST(Descriptor, FindsTypesByShortFullAndRos1Names) {
  const Descriptor* motion = &MotionField::descriptor();
  EXPECT_EQ(find_descriptor("MotionField"), motion);
  EXPECT_EQ(find_descriptor("tidal_msgs/msg/MotionField"), motion);
  EXPECT_EQ(find_descriptor("tidal_msgs/MotionField"), motion);
  EXPECT_EQ(find_descriptor("Motion"), nullptr);
  EXPECT_EQ(find_descriptor("other_msgs/MotionField"), nullptr);
  EXPECT_EQ(find_descriptor("tidal_msgs/msg/Field"), nullptr);
  EXPECT_EQ(test::find_descriptor("Point"), &test::Point::descriptor());
  EXPECT_EQ(find_descriptor("Point"), nullptr);  // the test package stays apart
}

TEST(Descriptor, ListsEveryTypeSortedByName) {
  const auto types = all_descriptors();
  EXPECT_EQ(types.size(), 12u);  // the files in messages/
  EXPECT_TRUE(std::is_sorted(types.begin(), types.end(),
                             [](auto* a, auto* b) { return a->name < b->name; }));
}

TEST(Descriptor, DescribesTheStructLayout) {
  const Descriptor& sample = SurrogateSample::descriptor();
  EXPECT_EQ(sample.size, sizeof(SurrogateSample));
  EXPECT_EQ(sample.align, alignof(SurrogateSample));
  ASSERT_EQ(sample.fields.size(), 6u);
  EXPECT_EQ(sample.fields[0].nested, &Header::descriptor());
  EXPECT_EQ(sample.fields[0].ros_type, "tidal_msgs/Header");
  EXPECT_EQ(sample.fields[4].offset, offsetof(SurrogateSample, quality));
  EXPECT_EQ(sample.fields[5].name, "source");
  EXPECT_EQ(sample.fields[5].primitive, Primitive::String);
  EXPECT_EQ(sample.fields[5].string_capacity, 32u);
  EXPECT_EQ(sample.fields[5].element_bytes, sizeof(BoundedString<32>));
  EXPECT_EQ(sample.trailing, nullptr);
  EXPECT_EQ(sample.bytes_with(100), sizeof(SurrogateSample));

  const Descriptor& status = ProcessStatus::descriptor();
  const Field& processes = status.fields[2];
  EXPECT_EQ(processes.shape, Shape::Bounded);
  EXPECT_EQ(processes.count, 16u);
  EXPECT_EQ(processes.element_bytes, sizeof(ProcessEntry));
  EXPECT_EQ(processes.ros_type, "tidal_msgs/ProcessEntry[<=16]");
  using Processes = decltype(ProcessStatus::processes);
  EXPECT_EQ(processes.elements_offset, offsetof(Processes, data_));

  const Descriptor& motion = MotionField::descriptor();
  ASSERT_NE(motion.trailing, nullptr);
  EXPECT_EQ(motion.trailing->name, "displacement_mm");
  EXPECT_EQ(motion.trailing->shape, Shape::Trailing);
  EXPECT_EQ(motion.trailing->element_bytes, sizeof(float));
  EXPECT_EQ(motion.trailing->offset + 8, sizeof(MotionField));
  EXPECT_EQ(motion.bytes_with(300), trailing_offset(sizeof(MotionField)) + 300 * sizeof(float));
}

TEST(Descriptor, KeepsConstantsAsWritten) {
  const auto constants = test::Primitives::descriptor().constants;
  ASSERT_EQ(constants.size(), 5u);
  EXPECT_EQ(constants[2].name, "MAX_HUGE");
  EXPECT_EQ(constants[2].primitive, Primitive::UInt64);
  EXPECT_EQ(constants[2].value, "0xFFFFFFFFFFFFFFFF");
  EXPECT_EQ(constants[4].value, R"("hello, \"world\"")");
  EXPECT_TRUE(Header::descriptor().constants.empty());
}

TEST(GeneratedTypes, StartWithTheMsgDefaultsAndHaveTheConstants) {
  const test::Primitives primitives;
  EXPECT_TRUE(primitives.flag);
  EXPECT_EQ(primitives.raw_byte, 255);
  EXPECT_EQ(primitives.letter, 'A');
  EXPECT_EQ(primitives.huge, INT64_MIN);
  EXPECT_EQ(primitives.huge_unsigned, UINT64_MAX);
  EXPECT_EQ(primitives.precise, -1.5e-3);
  EXPECT_EQ(primitives.label, "it's # not a comment");
  EXPECT_EQ(primitives.empty_label, "");
  static_assert(test::Primitives::YES);
  static_assert(test::Primitives::MIN_HUGE == INT64_MIN);
  static_assert(test::Primitives::MAX_HUGE == UINT64_MAX);
  static_assert(test::Primitives::GREETING == "hello, \"world\"");
  static_assert(ProcessEntry::STATE_STOPPING == 5);

  const test::Arrays arrays;
  EXPECT_EQ(arrays.switches, (std::array{true, false, true}));
  ASSERT_EQ(arrays.octets.size(), 3u);
  EXPECT_EQ(arrays.octets[2], 3);
  EXPECT_EQ(arrays.names[1], "b,c");
  EXPECT_EQ(arrays.corners[0].weight, 7);  // the nested type's default
  EXPECT_EQ(arrays.samples.capacity(), 0u);

  // The struct is what lives in shared memory: a trailing array is its last 8 bytes.
  static_assert(sizeof(MotionField) == offsetof(MotionField, displacement_mm) + 8);
}

}  // namespace
