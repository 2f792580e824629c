#include "emit.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <limits>
#include <map>
#include <set>

namespace tidal::msggen {
namespace {

using msg::Primitive;
using msg::Shape;
using Kind = Declaration::Kind;

using SpecsByName = std::map<std::string, const MessageSpec*, std::less<>>;

SpecsByName index(const std::vector<MessageSpec>& messages) {
  SpecsByName by_name;
  for (const auto& spec : messages) by_name.emplace(spec.name, &spec);
  return by_name;
}

struct PrimitiveText {
  std::string_view ros;  // as in a .msg file
  std::string_view cpp;  // the member type
  std::string_view enumerator;
};

PrimitiveText text_of(Primitive primitive) {
  switch (primitive) {
    case Primitive::Bool:
      return {"bool", "bool", "Bool"};
    case Primitive::Byte:
      return {"byte", "std::uint8_t", "Byte"};
    case Primitive::Char:
      return {"char", "std::uint8_t", "Char"};  // ROS 2 char is unsigned
    case Primitive::Int8:
      return {"int8", "std::int8_t", "Int8"};
    case Primitive::UInt8:
      return {"uint8", "std::uint8_t", "UInt8"};
    case Primitive::Int16:
      return {"int16", "std::int16_t", "Int16"};
    case Primitive::UInt16:
      return {"uint16", "std::uint16_t", "UInt16"};
    case Primitive::Int32:
      return {"int32", "std::int32_t", "Int32"};
    case Primitive::UInt32:
      return {"uint32", "std::uint32_t", "UInt32"};
    case Primitive::Int64:
      return {"int64", "std::int64_t", "Int64"};
    case Primitive::UInt64:
      return {"uint64", "std::uint64_t", "UInt64"};
    case Primitive::Float32:
      return {"float32", "float", "Float32"};
    case Primitive::Float64:
      return {"float64", "double", "Float64"};
    case Primitive::String:
      return {"string", "", "String"};
    case Primitive::Message:
      return {"", "", "Message"};
  }
  return {};
}

std::string_view shape_enumerator(Shape shape) {
  switch (shape) {
    case Shape::Single:
      return "Single";
    case Shape::Fixed:
      return "Fixed";
    case Shape::Bounded:
      return "Bounded";
    case Shape::Trailing:
      return "Trailing";
  }
  return {};
}

// The type as the schema text writes it: float64[3], string<=32, tidal_msgs/Header[<=4].
std::string ros_type(const Type& type, std::string_view package) {
  std::string text;
  if (type.primitive == Primitive::Message) {
    text = fmt::format("{}/{}", package, type.message);
  } else {
    text = std::string(text_of(type.primitive).ros);
    if (type.string_capacity != 0) text += fmt::format("<={}", type.string_capacity);
  }
  switch (type.shape) {
    case Shape::Single:
      break;
    case Shape::Fixed:
      text += fmt::format("[{}]", type.count);
      break;
    case Shape::Bounded:
      text += fmt::format("[<={}]", type.count);
      break;
    case Shape::Trailing:
      text += "[]";
      break;
  }
  return text;
}

std::string cpp_element_type(const Type& type) {
  if (type.primitive == Primitive::Message) return type.message;
  if (type.primitive == Primitive::String)
    return fmt::format("BoundedString<{}>", type.string_capacity);
  return std::string(text_of(type.primitive).cpp);
}

std::string cpp_member_type(const Type& type) {
  const auto element = cpp_element_type(type);
  switch (type.shape) {
    case Shape::Single:
      return element;
    case Shape::Fixed:
      return fmt::format("std::array<{}, {}>", element, type.count);
    case Shape::Bounded:
      return fmt::format("BoundedVector<{}, {}>", element, type.count);
    case Shape::Trailing:
      return fmt::format("TrailingArray<{}>", element);
  }
  return element;
}

std::string cpp_string_literal(std::string_view bytes) {
  std::string out = "\"";
  for (const char c : bytes) {
    const auto byte = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else if (byte < 0x20 || byte >= 0x7f) {
      out += fmt::format("\\{:03o}", byte);  // octal, unlike \x, stops after three digits
    } else {
      out += c;
    }
  }
  return out + "\"";
}

// A scalar as a C++ expression; strings as BoundedString initialisers unless `as_view`.
std::string cpp_scalar(const Scalar& scalar, bool as_view) {
  struct Visitor {
    bool as_view;
    std::string operator()(bool value) const { return value ? "true" : "false"; }
    std::string operator()(std::int64_t value) const {
      // -9223372036854775808 is not a literal in C++: the minus applies to a too-large number.
      if (value == std::numeric_limits<std::int64_t>::min()) return "(-9223372036854775807 - 1)";
      return fmt::format("{}", value);
    }
    std::string operator()(std::uint64_t value) const {
      return value > std::uint64_t{std::numeric_limits<std::int64_t>::max()}
                 ? fmt::format("{}u", value)
                 : fmt::format("{}", value);
    }
    std::string operator()(const FloatLiteral& value) const { return value.text; }
    std::string operator()(const std::string& value) const {
      if (as_view) return cpp_string_literal(value);
      return fmt::format("{{{}, {}}}", value.size(), cpp_string_literal(value));
    }
  };
  return std::visit(Visitor{as_view}, scalar);
}

std::string cpp_initialiser(const Declaration& decl) {
  if (decl.values.empty()) return "{}";
  if (decl.type.shape == Shape::Single) return cpp_scalar(decl.values.front(), false);
  std::string elements;
  for (const auto& value : decl.values) {
    if (!elements.empty()) elements += ", ";
    elements += cpp_scalar(value, false);
  }
  if (decl.type.shape == Shape::Fixed) return fmt::format("{{{{{}}}}}", elements);
  return fmt::format("{{{}, {{{}}}}}", decl.values.size(), elements);  // BoundedVector
}

// Nested types of `spec` in the order of first use, each once.
std::vector<std::string> direct_dependencies(const MessageSpec& spec) {
  std::vector<std::string> names;
  for (const auto& decl : spec.declarations)
    if (decl.type.primitive == Primitive::Message &&
        std::find(names.begin(), names.end(), decl.type.message) == names.end())
      names.push_back(decl.type.message);
  return names;
}

// Depth first, each once: the order ROS tools append dependency definitions in.
void collect_dependencies(const MessageSpec& spec, const SpecsByName& by_name,
                          std::vector<std::string>& out) {
  for (const auto& name : direct_dependencies(spec)) {
    if (std::find(out.begin(), out.end(), name) != out.end()) continue;
    out.push_back(name);
    collect_dependencies(*by_name.at(name), by_name, out);
  }
}

// Messages ordered so that each comes after the ones it contains.
std::vector<const MessageSpec*> dependency_order(const std::vector<MessageSpec>& messages) {
  const auto by_name = index(messages);
  std::vector<const MessageSpec*> order;
  std::set<std::string, std::less<>> placed;
  auto place = [&](auto& self, const MessageSpec& spec) -> void {
    if (placed.contains(spec.name)) return;
    for (const auto& name : direct_dependencies(spec)) self(self, *by_name.at(name));
    placed.insert(spec.name);
    order.push_back(&spec);
  };
  for (const auto& spec : messages) place(place, spec);
  return order;
}

std::string declaration_lines(const MessageSpec& spec, std::string_view package) {
  std::string text;
  for (const auto& decl : spec.declarations) {
    text += ros_type(decl.type, package);
    text += ' ';
    text += decl.name;
    if (decl.value_text) text += (decl.kind == Kind::Constant ? "=" : " ") + *decl.value_text;
    text += '\n';
  }
  return text;
}

std::string header_file(const MessageSpec& spec, const Options& options) {
  const auto file_name = std::filesystem::path(spec.file).filename().string();
  std::string out = fmt::format(
      "// Generated by tidal-msggen from {}; edit that file, not this one.\n"
      "#pragma once\n\n"
      "#include <array>\n#include <cstddef>\n#include <cstdint>\n#include <string_view>\n"
      "#include <type_traits>\n\n"
      "#include \"msg/descriptor.hpp\"\n#include \"msg/types.hpp\"\n",
      file_name);
  for (const auto& name : direct_dependencies(spec))
    out += fmt::format("#include \"{}/{}.hpp\"\n", options.include_prefix, snake_case(name));
  out += fmt::format("\nnamespace {} {{\n\n", options.cpp_namespace);

  std::size_t start = 0;
  while (start < spec.comment.size()) {
    auto end = spec.comment.find('\n', start);
    if (end == std::string::npos) end = spec.comment.size();
    out += fmt::format("// {}\n", std::string_view(spec.comment).substr(start, end - start));
    start = end + 1;
  }
  out += fmt::format("struct {} {{\n", spec.name);
  auto comment = [](const Declaration& decl) {
    // A backslash at the end of a // comment would swallow the next line of code.
    const auto end = decl.comment.find_last_not_of("\\ \t");
    return end == std::string::npos ? std::string() : "  // " + decl.comment.substr(0, end + 1);
  };
  bool any_constant = false;
  for (const auto& decl : spec.declarations) {
    if (decl.kind != Kind::Constant) continue;
    const bool is_string = decl.type.primitive == Primitive::String;
    out += fmt::format("  static constexpr {} {} = {};{}\n",
                       is_string ? "std::string_view" : cpp_element_type(decl.type), decl.name,
                       cpp_scalar(decl.values.front(), true), comment(decl));
    any_constant = true;
  }
  if (any_constant) out += '\n';
  const Declaration* last_field = nullptr;
  for (const auto& decl : spec.declarations) {
    if (decl.kind != Kind::Field) continue;
    out += fmt::format("  {} {} = {};{}\n", cpp_member_type(decl.type), decl.name,
                       cpp_initialiser(decl), comment(decl));
    last_field = &decl;
  }
  out += "\n  static const Descriptor& descriptor();\n};\n\n";
  out += fmt::format(
      "static_assert(std::is_trivially_copyable_v<{0}>, \"{0} is copied as bytes\");\n"
      "static_assert(std::is_standard_layout_v<{0}>, \"{0}'s fields are found by offsetof\");\n",
      spec.name);
  if (last_field != nullptr && last_field->type.shape == Shape::Trailing) {
    out += fmt::format(
        "static_assert(sizeof({0}) == offsetof({0}, {1}) + 8,\n"
        "              \"the trailing elements of {0} follow its last member\");\n",
        spec.name, last_field->name);
  }
  out += fmt::format("\n}}  // namespace {}\n", options.cpp_namespace);
  return out;
}

std::string all_header(const std::vector<MessageSpec>& messages, const Options& options) {
  std::vector<std::string> names;
  for (const auto& spec : messages) names.push_back(snake_case(spec.name));
  std::sort(names.begin(), names.end());
  std::string out = fmt::format(
      "// Generated by tidal-msggen: every {} message.\n#pragma once\n\n"
      "#include <span>\n#include <string_view>\n\n#include \"msg/descriptor.hpp\"\n",
      options.package);
  for (const auto& name : names)
    out += fmt::format("#include \"{}/{}.hpp\"\n", options.include_prefix, name);
  out += fmt::format(
      "\nnamespace {} {{\n\n"
      "// All {} message types, sorted by name.\n"
      "std::span<const Descriptor* const> all_descriptors();\n"
      "// By short name (\"Name\") or full name (\"{}/msg/Name\"); nullptr if none.\n"
      "const Descriptor* find_descriptor(std::string_view name);\n\n"
      "}}  // namespace {}\n",
      options.cpp_namespace, options.package, options.package, options.cpp_namespace);
  return out;
}

std::string field_entry(const MessageSpec& spec, const Declaration& decl,
                        std::string_view package) {
  const auto member = fmt::format("{}::{}", spec.name, decl.name);
  const bool bounded = decl.type.shape == Shape::Bounded;
  return fmt::format(
      "    {{.name = \"{}\",\n"
      "     .primitive = Primitive::{},\n"
      "     .shape = Shape::{},\n"
      "     .count = {},\n"
      "     .string_capacity = {},\n"
      "     .offset = offsetof({}, {}),\n"
      "     .element_bytes = sizeof({}),\n"
      "     .elements_offset = {},\n"
      "     .nested = {},\n"
      "     .ros_type = \"{}\"}},\n",
      decl.name, text_of(decl.type.primitive).enumerator, shape_enumerator(decl.type.shape),
      decl.type.count, decl.type.string_capacity, spec.name, decl.name, cpp_element_type(decl.type),
      // decltype keeps the template's comma out of the offsetof macro's arguments.
      bounded ? fmt::format("offsetof(decltype({}), data_)", member) : "0",
      decl.type.primitive == Primitive::Message ? fmt::format("&k{}Descriptor", decl.type.message)
                                                : "nullptr",
      ros_type(decl.type, package));
}

std::string descriptors_source(const std::vector<MessageSpec>& messages, const Options& options) {
  std::string out = fmt::format(
      "// Generated by tidal-msggen: the run-time descriptors of every {} message.\n"
      "#include <cstddef>\n\n#include \"{}/all.hpp\"\n\n"
      "namespace {} {{\nnamespace {{\n",
      options.package, options.include_prefix, options.cpp_namespace);

  for (const MessageSpec* spec : dependency_order(messages)) {
    const auto& name = spec->name;
    out += fmt::format("\nconstexpr {0} k{0}Default{{}};\n\n", name);
    out += fmt::format("constexpr Field k{}Fields[] = {{\n", name);
    std::size_t field_count = 0;
    for (const auto& decl : spec->declarations) {
      if (decl.kind != Kind::Field) continue;
      out += field_entry(*spec, decl, options.package);
      ++field_count;
    }
    out += "};\n";
    bool any_constant = false;
    for (const auto& decl : spec->declarations) {
      if (decl.kind != Kind::Constant) continue;
      if (!any_constant) out += fmt::format("\nconstexpr Constant k{}Constants[] = {{\n", name);
      out += fmt::format("    {{.name = \"{}\", .primitive = Primitive::{}, .value = {}}},\n",
                         decl.name, text_of(decl.type.primitive).enumerator,
                         cpp_string_literal(*decl.value_text));
      any_constant = true;
    }
    if (any_constant) out += "};\n";

    const auto text = schema_text(*spec, messages, options.package);
    std::string text_literal;
    std::size_t start = 0;
    while (start < text.size()) {
      const auto end = text.find('\n', start) + 1;
      text_literal +=
          fmt::format("\n        {}", cpp_string_literal(text.substr(start, end - start)));
      start = end;
    }
    out += fmt::format(
        "\nconstexpr Descriptor k{0}Descriptor = {{\n"
        "    .name = \"{0}\",\n"
        "    .type_name = \"{1}/msg/{0}\",\n"
        "    .schema_text ={2},\n"
        "    .schema_hash = {3:#018x},\n"
        "    .size = sizeof({0}),\n"
        "    .align = alignof({0}),\n"
        "    .fields = k{0}Fields,\n"
        "    .constants = {4},\n"
        "    .trailing = {5},\n"
        "    .default_message = &k{0}Default,\n"
        "}};\n",
        name, options.package, text_literal, msg::fnv1a_64(text),
        any_constant ? fmt::format("k{}Constants", name) : "{}",
        spec->has_trailing() ? fmt::format("&k{}Fields[{}]", name, field_count - 1) : "nullptr");
  }

  std::vector<std::string> names;
  for (const auto& spec : messages) names.push_back(spec.name);
  std::sort(names.begin(), names.end());
  out += "\nconstexpr const Descriptor* kAllDescriptors[] = {\n";
  for (const auto& name : names) out += fmt::format("    &k{}Descriptor,\n", name);
  out += "};\n\n}  // namespace\n\n";
  for (const auto& name : names)
    out += fmt::format("const Descriptor& {0}::descriptor() {{ return k{0}Descriptor; }}\n", name);
  out += fmt::format(
      "\nstd::span<const Descriptor* const> all_descriptors() {{ return kAllDescriptors; }}\n\n"
      "const Descriptor* find_descriptor(std::string_view name) {{\n"
      "  for (const Descriptor* type : kAllDescriptors) {{\n"
      "    // Also \"{0}/Name\", the ROS 1 style some MCAP writers use.\n"
      "    const bool short_form = name.size() == {1} + type->name.size() &&\n"
      "                            name.starts_with(\"{0}/\") && name.ends_with(type->name);\n"
      "    if (name == type->name || name == type->type_name || short_form) return type;\n"
      "  }}\n"
      "  return nullptr;\n"
      "}}\n\n"
      "}}  // namespace {2}\n",
      options.package, options.package.size() + 1, options.cpp_namespace);
  return out;
}

}  // namespace

std::string schema_text(const MessageSpec& spec, const std::vector<MessageSpec>& messages,
                        std::string_view package) {
  const auto by_name = index(messages);
  std::string text = declaration_lines(spec, package);
  std::vector<std::string> dependencies;
  collect_dependencies(spec, by_name, dependencies);
  for (const auto& name : dependencies) {
    text += std::string(80, '=') + '\n';
    text += fmt::format("MSG: {}/{}\n", package, name);
    text += declaration_lines(*by_name.at(name), package);
  }
  return text;
}

std::vector<GeneratedFile> generate(const std::vector<MessageSpec>& messages,
                                    const Options& options) {
  std::vector<GeneratedFile> files;
  for (const auto& spec : messages)
    files.push_back({snake_case(spec.name) + ".hpp", header_file(spec, options)});
  files.push_back({"all.hpp", all_header(messages, options)});
  files.push_back({"descriptors.cpp", descriptors_source(messages, options)});
  return files;
}

}  // namespace tidal::msggen
