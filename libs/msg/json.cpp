#include "msg/json.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "msg/field_memory.hpp"

namespace tidal::msg {
namespace {

using detail::Elements;
using detail::load_u32;
using detail::store_u32;

template <typename T>
T load(const std::byte* at) {
  T value;
  std::memcpy(&value, at, sizeof value);
  return value;
}

template <typename T>
void store(std::byte* at, T value) {
  std::memcpy(at, &value, sizeof value);
}

Json message_to_json(const Descriptor& type, const std::byte* message);

Json element_to_json(const Field& field, const std::byte* element) {
  switch (field.primitive) {
    case Primitive::Bool:
      return load<bool>(element);
    case Primitive::Byte:
    case Primitive::Char:
    case Primitive::UInt8:
      return load<std::uint8_t>(element);
    case Primitive::Int8:
      return load<std::int8_t>(element);
    case Primitive::Int16:
      return load<std::int16_t>(element);
    case Primitive::UInt16:
      return load<std::uint16_t>(element);
    case Primitive::Int32:
      return load<std::int32_t>(element);
    case Primitive::UInt32:
      return load<std::uint32_t>(element);
    case Primitive::Int64:
      return load<std::int64_t>(element);
    case Primitive::UInt64:
      return load<std::uint64_t>(element);
    case Primitive::Float32:
      return static_cast<double>(load<float>(element));
    case Primitive::Float64:
      return load<double>(element);
    case Primitive::String: {
      const std::uint32_t size = std::min(load_u32(element), field.string_capacity);
      return std::string(reinterpret_cast<const char*>(element + detail::kStringCharsOffset), size);
    }
    case Primitive::Message:
      return message_to_json(*field.nested, element);
  }
  return nullptr;
}

Json message_to_json(const Descriptor& type, const std::byte* message) {
  Json object = Json::object();
  for (const Field& field : type.fields) {
    auto* member = const_cast<std::byte*>(message + field.offset);  // read only
    const Elements elements = detail::elements_of(field, member);
    if (field.shape == Shape::Single) {
      object[std::string(field.name)] = element_to_json(field, elements.first);
      continue;
    }
    const std::uint32_t count = detail::used_count(field, member, elements.bound);
    Json array = Json::array();
    for (std::uint32_t i = 0; i < count; ++i)
      array.push_back(element_to_json(field, elements.first + i * field.element_bytes));
    object[std::string(field.name)] = std::move(array);
  }
  return object;
}

std::string_view ros_name(Primitive primitive) {
  switch (primitive) {
    case Primitive::Byte:
      return "byte";
    case Primitive::Char:
      return "char";
    case Primitive::Int8:
      return "int8";
    case Primitive::UInt8:
      return "uint8";
    case Primitive::Int16:
      return "int16";
    case Primitive::UInt16:
      return "uint16";
    case Primitive::Int32:
      return "int32";
    case Primitive::UInt32:
      return "uint32";
    case Primitive::Int64:
      return "int64";
    case Primitive::UInt64:
      return "uint64";
    default:
      return "";
  }
}

template <typename T>
std::optional<std::string> store_unsigned(const Json& json, Primitive primitive,
                                          std::byte* element) {
  if (!json.is_number_integer() || (!json.is_number_unsigned() && json.get<std::int64_t>() < 0))
    return "expected an unsigned integer";
  const auto value = json.get<std::uint64_t>();
  if (value > std::numeric_limits<T>::max())
    return fmt::format("{} is out of range for {}", value, ros_name(primitive));
  store(element, static_cast<T>(value));
  return std::nullopt;
}

template <typename T>
std::optional<std::string> store_signed(const Json& json, Primitive primitive, std::byte* element) {
  if (!json.is_number_integer()) return "expected an integer";
  const bool fits = json.is_number_unsigned()
                        ? json.get<std::uint64_t>() <= std::uint64_t{std::numeric_limits<T>::max()}
                        : json.get<std::int64_t>() >= std::numeric_limits<T>::min() &&
                              json.get<std::int64_t>() <= std::numeric_limits<T>::max();
  if (!fits) return fmt::format("{} is out of range for {}", json.dump(), ros_name(primitive));
  store(element, static_cast<T>(json.get<std::int64_t>()));
  return std::nullopt;
}

template <typename T>
std::optional<std::string> store_float(const Json& json, std::byte* element) {
  if (json.is_null()) {
    store(element, std::numeric_limits<T>::quiet_NaN());
    return std::nullopt;
  }
  if (!json.is_number()) return "expected a number (or null for NaN)";
  const double value = json.get<double>();
  if (std::isfinite(value) && std::fabs(value) > std::numeric_limits<T>::max())
    return fmt::format("{} is out of range for float32", json.dump());
  store(element, static_cast<T>(value));
  return std::nullopt;
}

std::optional<std::string> message_from_json(const Descriptor& type, const Json& json,
                                             std::byte* message);

std::optional<std::string> element_from_json(const Field& field, const Json& json,
                                             std::byte* element) {
  switch (field.primitive) {
    case Primitive::Bool:
      if (!json.is_boolean()) return "expected true or false";
      store(element, json.get<bool>());
      return std::nullopt;
    case Primitive::Byte:
    case Primitive::Char:
    case Primitive::UInt8:
      return store_unsigned<std::uint8_t>(json, field.primitive, element);
    case Primitive::UInt16:
      return store_unsigned<std::uint16_t>(json, field.primitive, element);
    case Primitive::UInt32:
      return store_unsigned<std::uint32_t>(json, field.primitive, element);
    case Primitive::UInt64:
      return store_unsigned<std::uint64_t>(json, field.primitive, element);
    case Primitive::Int8:
      return store_signed<std::int8_t>(json, field.primitive, element);
    case Primitive::Int16:
      return store_signed<std::int16_t>(json, field.primitive, element);
    case Primitive::Int32:
      return store_signed<std::int32_t>(json, field.primitive, element);
    case Primitive::Int64:
      return store_signed<std::int64_t>(json, field.primitive, element);
    case Primitive::Float32:
      return store_float<float>(json, element);
    case Primitive::Float64:
      return store_float<double>(json, element);
    case Primitive::String: {
      if (!json.is_string()) return "expected a string";
      const auto& text = json.get_ref<const std::string&>();
      if (text.size() > field.string_capacity)
        return fmt::format("string of {} bytes exceeds string<={}", text.size(),
                           field.string_capacity);
      store_u32(element, static_cast<std::uint32_t>(text.size()));
      std::memcpy(element + detail::kStringCharsOffset, text.c_str(), text.size() + 1);
      return std::nullopt;
    }
    case Primitive::Message:
      return message_from_json(*field.nested, json, element);
  }
  return "unsupported field type";
}

// Prefixes an error from inside `path` with it: "a" + "b: x" -> "a.b: x", "a" + "x" -> "a: x".
std::string at(std::string_view path, const std::string& error, bool nested_message) {
  return nested_message ? fmt::format("{}.{}", path, error) : fmt::format("{}: {}", path, error);
}

std::optional<std::string> field_from_json(const Field& field, const Json& json,
                                           std::byte* member) {
  const bool nested = field.primitive == Primitive::Message;
  const Elements elements = detail::elements_of(field, member);
  if (field.shape == Shape::Single) {
    if (nested && !json.is_object()) return at(field.name, "expected an object", false);
    if (auto error = element_from_json(field, json, elements.first))
      return at(field.name, *error, nested);
    return std::nullopt;
  }
  if (!json.is_array()) return at(field.name, "expected an array", false);
  const std::size_t count = json.size();
  if (field.shape == Shape::Fixed && count != elements.bound)
    return at(field.name, fmt::format("expected {} elements, got {}", elements.bound, count),
              false);
  if (field.shape == Shape::Bounded && count > elements.bound)
    return at(field.name, fmt::format("{} elements exceed the bound of {}", count, elements.bound),
              false);
  if (field.shape == Shape::Trailing && count > elements.bound)
    return at(field.name,
              fmt::format("{} elements exceed the trailing capacity of {}", count, elements.bound),
              false);
  for (std::size_t i = 0; i < count; ++i) {
    const auto path = fmt::format("{}[{}]", field.name, i);
    if (nested && !json[i].is_object()) return at(path, "expected an object", false);
    if (auto error = element_from_json(field, json[i], elements.first + i * field.element_bytes))
      return at(path, *error, nested);
  }
  if (field.shape != Shape::Fixed) store_u32(member, static_cast<std::uint32_t>(count));
  return std::nullopt;
}

std::optional<std::string> message_from_json(const Descriptor& type, const Json& json,
                                             std::byte* message) {
  for (const auto& [key, value] : json.items()) {
    const Field* field = nullptr;
    for (const Field& candidate : type.fields)
      if (candidate.name == key) field = &candidate;
    if (field == nullptr) {
      std::string names;
      for (const Field& candidate : type.fields)
        names += fmt::format("{}{}", names.empty() ? "" : ", ", candidate.name);
      return fmt::format("{}: no such field in {} (it has {})", key, type.name, names);
    }
    if (auto error = field_from_json(*field, value, message + field->offset)) return error;
  }
  return std::nullopt;
}

}  // namespace

Json to_json(const Descriptor& type, const void* message) {
  return message_to_json(type, static_cast<const std::byte*>(message));
}

std::optional<std::string> from_json(const Descriptor& type, const Json& json, void* message) {
  if (!json.is_object()) return fmt::format("expected a JSON object for {}", type.name);
  return message_from_json(type, json, static_cast<std::byte*>(message));
}

}  // namespace tidal::msg
