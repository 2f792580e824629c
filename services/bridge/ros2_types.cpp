#include "services/bridge/ros2_types.hpp"

#include <fmt/format.h>
#include <openssl/evp.h>

#include <cstdint>
#include <map>
#include <stdexcept>
#include <vector>

namespace tidal::services::bridge {

namespace {

// type_description_interfaces/msg/FieldType: the id of a single value of each primitive; an
// array T[N] adds 48, a bounded sequence T[<=N] 96, an unbounded one T[] 144.
int single_type_id(const msg::Field& field) {
  using msg::Primitive;
  switch (field.primitive) {
    case Primitive::Message:
      return 1;
    case Primitive::Int8:
      return 2;
    case Primitive::UInt8:
    case Primitive::Char:  // a .msg char is an IDL uint8 (rosidl_adapter)
      return 3;
    case Primitive::Int16:
      return 4;
    case Primitive::UInt16:
      return 5;
    case Primitive::Int32:
      return 6;
    case Primitive::UInt32:
      return 7;
    case Primitive::Int64:
      return 8;
    case Primitive::UInt64:
      return 9;
    case Primitive::Float32:
      return 10;
    case Primitive::Float64:
      return 11;
    case Primitive::Bool:
      return 15;
    case Primitive::Byte:
      return 16;
    case Primitive::String:
      return field.string_capacity > 0 ? 21 : 17;  // BOUNDED_STRING, STRING
  }
  throw std::logic_error("type_hash: a primitive without a ROS 2 field type");
}

int type_id(const msg::Field& field) {
  switch (field.shape) {
    case msg::Shape::Single:
      return single_type_id(field);
    case msg::Shape::Fixed:
      return single_type_id(field) + 48;
    case msg::Shape::Bounded:
      return single_type_id(field) + 96;
    case msg::Shape::Trailing:
      return single_type_id(field) + 144;
  }
  throw std::logic_error("type_hash: a shape without a ROS 2 field type");
}

std::string field_json(std::string_view name, int id, std::uint32_t capacity,
                       std::uint32_t string_capacity, std::string_view nested) {
  return fmt::format(
      R"({{"name": "{}", "type": {{"type_id": {}, "capacity": {}, "string_capacity": {}, )"
      R"("nested_type_name": "{}"}}}})",
      name, id, capacity, string_capacity, nested);
}

std::string individual_json(const msg::Descriptor& type) {
  std::string fields;
  for (const msg::Field& field : type.fields) {
    if (!fields.empty()) fields += ", ";
    fields += field_json(field.name, type_id(field), field.count, field.string_capacity,
                         field.nested ? field.nested->type_name : "");
  }
  // rosidl gives a message without fields one uint8, as IDL has no empty structures.
  if (type.fields.empty()) fields = field_json("structure_needs_at_least_one_member", 3, 0, 0, "");
  return fmt::format(R"({{"type_name": "{}", "fields": [{}]}})", type.type_name, fields);
}

void collect_nested(const msg::Descriptor& type,
                    std::map<std::string_view, const msg::Descriptor*>& found) {
  for (const msg::Field& field : type.fields)
    if (field.nested && found.emplace(field.nested->type_name, field.nested).second)
      collect_nested(*field.nested, found);
}

}  // namespace

std::string dds_topic_name(std::string_view topic) {
  return "rt" + std::string(topic);
}

std::string dds_type_name(const msg::Descriptor& type) {
  // "package/msg/Name" → "package::msg::dds_::Name_"
  const std::string_view full = type.type_name;
  const std::size_t last = full.rfind('/');
  std::string scope(full.substr(0, last));
  for (std::size_t at = scope.find('/'); at != std::string::npos; at = scope.find('/', at))
    scope.replace(at, 1, "::");
  return fmt::format("{}::dds_::{}_", scope, full.substr(last + 1));
}

std::string type_description_json(const msg::Descriptor& type) {
  std::map<std::string_view, const msg::Descriptor*> nested;  // sorted by name, as rosidl
  collect_nested(type, nested);
  std::string referenced;
  for (const auto& [name, descriptor] : nested) {
    if (!referenced.empty()) referenced += ", ";
    referenced += individual_json(*descriptor);
  }
  return fmt::format(R"({{"type_description": {}, "referenced_type_descriptions": [{}]}})",
                     individual_json(type), referenced);
}

std::string type_hash(const msg::Descriptor& type) {
  const std::string text = type_description_json(type);
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(text.data(), text.size(), digest, &length, EVP_sha256(), nullptr) != 1)
    throw std::runtime_error("type_hash: OpenSSL's SHA-256 failed");
  std::string hash = "RIHS01_";
  for (unsigned int i = 0; i < length; ++i) hash += fmt::format("{:02x}", digest[i]);
  return hash;
}

std::string type_hash_user_data(const msg::Descriptor& type) {
  return fmt::format("typehash={};", type_hash(type));
}

}  // namespace tidal::services::bridge
