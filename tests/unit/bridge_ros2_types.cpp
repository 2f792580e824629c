// ROS 2's names and type hashes of Tidal's types (services/bridge/ros2_types.cpp): the RIHS01
// hashes of std_msgs/msg/String and std_msgs/msg/Header (with its nested Time) as ROS 2 Jazzy
// ships them, computed from hand-built descriptors of those types; Tidal's own types against
// values computed by an independent Python version of rosidl's algorithm (json.dumps +
// hashlib, the script in the comment below).
#include <gtest/gtest.h>

#include "msg/model_info.hpp"
#include "msg/process_status.hpp"
#include "msg/surrogate_sample.hpp"
#include "services/bridge/ros2_types.hpp"

namespace tidal::services::bridge {
namespace {

using msg::Descriptor;
using msg::Field;
using msg::Primitive;
using msg::Shape;

constexpr Field single(std::string_view name, Primitive primitive,
                       const Descriptor* nested = nullptr) {
  return Field{.name = name,
               .primitive = primitive,
               .shape = Shape::Single,
               .count = 0,
               .string_capacity = 0,
               .offset = 0,
               .element_bytes = 0,
               .elements_offset = 0,
               .nested = nested,
               .ros_type = ""};
}

constexpr Descriptor descriptor(std::string_view type_name, std::span<const Field> fields) {
  return Descriptor{.name = type_name.substr(type_name.rfind('/') + 1),
                    .type_name = type_name,
                    .schema_text = "",
                    .schema_hash = 0,
                    .size = 0,
                    .align = 1,
                    .fields = fields,
                    .constants = {},
                    .trailing = nullptr};
}

const Field kStringFields[] = {single("data", Primitive::String)};
const Descriptor kString = descriptor("std_msgs/msg/String", kStringFields);
const Field kTimeFields[] = {single("sec", Primitive::Int32), single("nanosec", Primitive::UInt32)};
const Descriptor kTime = descriptor("builtin_interfaces/msg/Time", kTimeFields);
const Field kHeaderFields[] = {single("stamp", Primitive::Message, &kTime),
                               single("frame_id", Primitive::String)};
const Descriptor kHeader = descriptor("std_msgs/msg/Header", kHeaderFields);

TEST(Ros2TypeHash, IsStdMsgsStringsAsRos2ShipsIt) {
  EXPECT_EQ(type_hash(kString),
            "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18");
}

TEST(Ros2TypeHash, IsStdMsgsHeadersWithItsNestedTime) {
  EXPECT_EQ(type_hash(kTime),
            "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197");
  EXPECT_EQ(type_hash(kHeader),
            "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01");
}

TEST(Ros2TypeHash, DescribesTheTypeAsRosidlsJson) {
  EXPECT_EQ(type_description_json(kHeader),
            R"({"type_description": {"type_name": "std_msgs/msg/Header", "fields": [)"
            R"({"name": "stamp", "type": {"type_id": 1, "capacity": 0, "string_capacity": 0, )"
            R"("nested_type_name": "builtin_interfaces/msg/Time"}}, {"name": "frame_id", )"
            R"("type": {"type_id": 17, "capacity": 0, "string_capacity": 0, )"
            R"("nested_type_name": ""}}]}, "referenced_type_descriptions": [{"type_name": )"
            R"("builtin_interfaces/msg/Time", "fields": [{"name": "sec", "type": {"type_id": 6, )"
            R"("capacity": 0, "string_capacity": 0, "nested_type_name": ""}}, {"name": )"
            R"("nanosec", "type": {"type_id": 7, "capacity": 0, "string_capacity": 0, )"
            R"("nested_type_name": ""}}]}]})");
}

// Expected values from Python, written from REP 2011 and rosidl_generator_type_description and
// checked on the std_msgs hashes above:
//   f = lambda n, t, c=0, s=0, r='': {'name': n, 'type': {'type_id': t, 'capacity': c,
//       'string_capacity': s, 'nested_type_name': r}}
//   'RIHS01_' + sha256(json.dumps(d, separators=(', ', ': ')).encode()).hexdigest()
TEST(Ros2TypeHash, OfTidalTypesBoundedStringsAndSequencesIncluded) {
  // string<=32 is BOUNDED_STRING (21, string_capacity 32); Header a nested type.
  EXPECT_EQ(type_hash(msg::SurrogateSample::descriptor()),
            "RIHS01_42e648ea76e5851de84fcb9b6430c04a83ebffc7c71f9343e3b3d50205e25386");
  // ProcessEntry[<=16] is NESTED_TYPE_BOUNDED_SEQUENCE (97, capacity 16); referenced types
  // sorted by name.
  EXPECT_EQ(type_hash(msg::ProcessStatus::descriptor()),
            "RIHS01_623b0567459a72e96a5ab57aae9344a914da7dc752924dfb1ef350eebb964887");
}

TEST(Ros2TypeHash, GoesIntoUserDataAsRmwDdsCommonWritesIt) {
  EXPECT_EQ(type_hash_user_data(kString),
            "typehash=RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18;");
}

TEST(Ros2Names, PutTopicsUnderRtAndTypesInTheDdsModule) {
  EXPECT_EQ(dds_topic_name("/breathing/surrogate"), "rt/breathing/surrogate");
  EXPECT_EQ(dds_type_name(msg::SurrogateSample::descriptor()),
            "tidal_msgs::msg::dds_::SurrogateSample_");
  EXPECT_EQ(dds_type_name(msg::ModelInfo::descriptor()), "tidal_msgs::msg::dds_::ModelInfo_");
  EXPECT_EQ(dds_type_name(kString), "std_msgs::msg::dds_::String_");
}

}  // namespace
}  // namespace tidal::services::bridge
