#include "parse.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <limits>
#include <map>
#include <set>

namespace tidal::msggen {
namespace {

using msg::Primitive;
using msg::Shape;

struct PrimitiveName {
  std::string_view name;
  Primitive primitive;
};
constexpr std::array kPrimitives = {
    PrimitiveName{"bool", Primitive::Bool},       PrimitiveName{"byte", Primitive::Byte},
    PrimitiveName{"char", Primitive::Char},       PrimitiveName{"int8", Primitive::Int8},
    PrimitiveName{"uint8", Primitive::UInt8},     PrimitiveName{"int16", Primitive::Int16},
    PrimitiveName{"uint16", Primitive::UInt16},   PrimitiveName{"int32", Primitive::Int32},
    PrimitiveName{"uint32", Primitive::UInt32},   PrimitiveName{"int64", Primitive::Int64},
    PrimitiveName{"uint64", Primitive::UInt64},   PrimitiveName{"float32", Primitive::Float32},
    PrimitiveName{"float64", Primitive::Float64}, PrimitiveName{"string", Primitive::String},
};

// Lower-case words a field could be named that C++ would not accept as a member name.
const std::set<std::string_view> kReservedFieldNames = {
    "alignas",       "alignof",     "and",
    "and_eq",        "asm",         "auto",
    "bitand",        "bitor",       "bool",
    "break",         "case",        "catch",
    "char",          "char8_t",     "char16_t",
    "char32_t",      "class",       "compl",
    "concept",       "const",       "consteval",
    "constexpr",     "constinit",   "const_cast",
    "continue",      "co_await",    "co_return",
    "co_yield",      "decltype",    "default",
    "delete",        "do",          "double",
    "dynamic_cast",  "else",        "enum",
    "explicit",      "export",      "extern",
    "false",         "float",       "for",
    "friend",        "goto",        "if",
    "inline",        "int",         "long",
    "mutable",       "namespace",   "new",
    "noexcept",      "not",         "not_eq",
    "nullptr",       "operator",    "or",
    "or_eq",         "private",     "protected",
    "public",        "register",    "reinterpret_cast",
    "requires",      "return",      "short",
    "signed",        "sizeof",      "static",
    "static_assert", "static_cast", "struct",
    "switch",        "template",    "this",
    "thread_local",  "throw",       "true",
    "try",           "typedef",     "typeid",
    "typename",      "union",       "unsigned",
    "using",         "virtual",     "void",
    "volatile",      "wchar_t",     "while",
    "xor",           "xor_eq",
    "descriptor",  // every generated struct has a static descriptor()
};

// Names libs/msg already gives to types in tidal::msg.
const std::set<std::string_view> kReservedTypeNames = {
    "BoundedString", "BoundedVector", "Buffer",    "Constant", "Descriptor",   "Field",
    "Json",          "Message",       "Primitive", "Shape",    "TrailingArray"};

// Headers of libs/msg share the msg/ include prefix with the generated ones.
const std::set<std::string_view> kReservedFileNames = {"all",        "buffer", "cdr",
                                                       "descriptor", "json",   "types"};

std::string_view trim(std::string_view text) {
  const auto first = text.find_first_not_of(" \t\r");
  if (first == std::string_view::npos) return {};
  const auto last = text.find_last_not_of(" \t\r");
  return text.substr(first, last - first + 1);
}

bool is_name_char(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_';
}

bool is_lower(char c) {
  return c >= 'a' && c <= 'z';
}
bool is_upper(char c) {
  return c >= 'A' && c <= 'Z';
}
bool is_digit(char c) {
  return c >= '0' && c <= '9';
}

// [a-z](_?[a-z0-9]+)* for fields, [A-Z](_?[A-Z0-9]+)* for constants: the ROS 2 rules.
bool is_snake_case(std::string_view name, bool upper) {
  auto letter = upper ? is_upper : is_lower;
  if (name.empty() || !letter(name.front()) || name.back() == '_') return false;
  for (std::size_t i = 1; i < name.size(); ++i) {
    const char c = name[i];
    if (c == '_' ? name[i - 1] == '_' : !(letter(c) || is_digit(c))) return false;
  }
  return true;
}

// [A-Z][A-Za-z0-9]*
bool is_camel_case(std::string_view name) {
  if (name.empty() || !is_upper(name.front())) return false;
  return std::all_of(name.begin(), name.end(),
                     [](char c) { return is_lower(c) || is_upper(c) || is_digit(c); });
}

// [+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?
bool is_decimal(std::string_view text) {
  std::size_t i = 0;
  auto digits = [&] {
    const std::size_t start = i;
    while (i < text.size() && is_digit(text[i])) ++i;
    return i - start;
  };
  if (i < text.size() && (text[i] == '+' || text[i] == '-')) ++i;
  std::size_t mantissa = digits();
  if (i < text.size() && text[i] == '.') {
    ++i;
    mantissa += digits();
  }
  if (mantissa == 0) return false;
  if (i < text.size() && (text[i] == 'e' || text[i] == 'E')) {
    ++i;
    if (i < text.size() && (text[i] == '+' || text[i] == '-')) ++i;
    if (digits() == 0) return false;
  }
  return i == text.size();
}

// Where the comment starts, or npos. A quote opens a string only at the start of a value,
// so that an apostrophe inside an unquoted string does not hide the comment.
std::size_t comment_start(std::string_view line) {
  char quote = 0;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quote != 0) {
      if (c == '\\') {
        ++i;
      } else if (c == quote) {
        quote = 0;
      }
    } else if (c == '#') {
      return i;
    } else if ((c == '"' || c == '\'') &&
               (i == 0 || std::string_view(" \t=[,").find(line[i - 1]) != std::string_view::npos)) {
      quote = c;
    }
  }
  return std::string_view::npos;
}

std::optional<std::uint32_t> parse_bound(std::string_view digits) {
  std::uint32_t value = 0;
  const auto* end = digits.data() + digits.size();
  const auto [ptr, ec] = std::from_chars(digits.data(), end, value);
  if (ec != std::errc() || ptr != end || digits.empty() || value == 0) return std::nullopt;
  return value;
}

// Parses `float64`, `string<=32`, `Header[<=4]`, `tidal_msgs/Header[]`, ...
std::optional<Type> parse_type(std::string_view token, std::string& error) {
  Type type;
  std::string_view base = token;
  if (const auto open = token.find('['); open != std::string_view::npos) {
    if (token.back() != ']') {
      error = fmt::format("malformed array type `{}`", token);
      return std::nullopt;
    }
    base = token.substr(0, open);
    const auto inside = token.substr(open + 1, token.size() - open - 2);
    if (inside.empty()) {
      type.shape = Shape::Trailing;
    } else {
      const bool bounded = inside.starts_with("<=");
      const auto count = parse_bound(bounded ? inside.substr(2) : inside);
      if (!count) {
        error = fmt::format("array size in `{}` must be a positive integer", token);
        return std::nullopt;
      }
      type.shape = bounded ? Shape::Bounded : Shape::Fixed;
      type.count = *count;
    }
  }
  if (const auto bound = base.find("<="); bound != std::string_view::npos) {
    if (base.substr(0, bound) != "string") {
      error = fmt::format("only strings take a bound (`string<=N`), not `{}`", base);
      return std::nullopt;
    }
    const auto capacity = parse_bound(base.substr(bound + 2));
    if (!capacity) {
      error = fmt::format("string bound in `{}` must be a positive integer", token);
      return std::nullopt;
    }
    type.primitive = Primitive::String;
    type.string_capacity = *capacity;
    return type;
  }
  for (const auto& [name, primitive] : kPrimitives) {
    if (base == name) {
      type.primitive = primitive;
      return type;
    }
  }
  // [package/[msg/]]Name, package in lower_snake_case.
  std::string_view package;
  std::string_view name = base;
  if (const auto slash = base.find('/'); slash != std::string_view::npos) {
    package = base.substr(0, slash);
    name = base.substr(slash + 1);
    if (name.starts_with("msg/")) name.remove_prefix(4);
  }
  const bool valid_package =
      package.empty() ||
      (is_lower(package.front()) && std::all_of(package.begin(), package.end(), [](char c) {
         return is_lower(c) || is_digit(c) || c == '_';
       }));
  if (!valid_package || !is_camel_case(name)) {
    if (base == "wstring" || base == "time" || base == "duration")
      error = fmt::format("`{}` is not supported by Tidal messages", base);
    else
      error = fmt::format("unknown type `{}`", base);
    return std::nullopt;
  }
  type.primitive = Primitive::Message;
  type.package = std::string(package);
  type.message = std::string(name);
  return type;
}

bool is_unsigned(Primitive p) {
  return p == Primitive::Byte || p == Primitive::Char || p == Primitive::UInt8 ||
         p == Primitive::UInt16 || p == Primitive::UInt32 || p == Primitive::UInt64;
}

int integer_bits(Primitive p) {
  switch (p) {
    case Primitive::Byte:
    case Primitive::Char:
    case Primitive::Int8:
    case Primitive::UInt8:
      return 8;
    case Primitive::Int16:
    case Primitive::UInt16:
      return 16;
    case Primitive::Int32:
    case Primitive::UInt32:
      return 32;
    default:
      return 64;
  }
}

std::string_view primitive_name(const Type& type) {
  for (const auto& [name, primitive] : kPrimitives)
    if (primitive == type.primitive) return name;
  return "message";
}

std::optional<std::string> unquote(std::string_view text, std::string& error) {
  if (text.empty() || (text.front() != '"' && text.front() != '\'')) return std::string(text);
  const char quote = text.front();
  if (text.size() < 2 || text.back() != quote) {
    error = fmt::format("string {} has no closing {}", text, quote);
    return std::nullopt;
  }
  std::string out;
  const auto body = text.substr(1, text.size() - 2);
  for (std::size_t i = 0; i < body.size(); ++i) {
    char c = body[i];
    if (c == quote) {
      error = fmt::format("unescaped {} inside string {}", quote, text);
      return std::nullopt;
    }
    if (c != '\\') {
      out += c;
      continue;
    }
    if (++i == body.size()) {
      error = fmt::format("string {} ends in a lone backslash", text);
      return std::nullopt;
    }
    c = body[i];
    const std::string_view simple = "'\"\\abfnrtv";
    const std::string_view meaning = "'\"\\\a\b\f\n\r\t\v";
    if (const auto k = simple.find(c); k != std::string_view::npos) {
      out += meaning[k];
    } else if (c == 'x' && i + 2 < body.size() &&
               std::isxdigit(static_cast<unsigned char>(body[i + 1])) &&
               std::isxdigit(static_cast<unsigned char>(body[i + 2]))) {
      out +=
          static_cast<char>(std::strtol(std::string(body.substr(i + 1, 2)).c_str(), nullptr, 16));
      i += 2;
    } else if (c >= '0' && c <= '7') {
      std::size_t n = 1;
      while (n < 3 && i + n < body.size() && body[i + n] >= '0' && body[i + n] <= '7') ++n;
      const long code = std::strtol(std::string(body.substr(i, n)).c_str(), nullptr, 8);
      if (code > 255) {
        error = fmt::format("octal escape in {} is over \\377", text);
        return std::nullopt;
      }
      out += static_cast<char>(code);
      i += n - 1;
    } else {
      error = fmt::format("unsupported escape \\{} in string {}", c, text);
      return std::nullopt;
    }
  }
  return out;
}

std::optional<Scalar> parse_integer(const Type& type, std::string_view text, std::string& error) {
  const bool negative = text.starts_with('-');
  std::string_view digits = (negative || text.starts_with('+')) ? text.substr(1) : text;
  int base = 10;
  if (digits.starts_with("0x") || digits.starts_with("0X")) {
    base = 16;
    digits.remove_prefix(2);
  }
  std::uint64_t magnitude = 0;
  const auto* end = digits.data() + digits.size();
  const auto [ptr, ec] = std::from_chars(digits.data(), end, magnitude, base);
  if (digits.empty() || ptr != end || ec == std::errc::invalid_argument) {
    error = fmt::format("`{}` is not an integer", text);
    return std::nullopt;
  }
  const int bits = integer_bits(type.primitive);
  const std::string_view name = primitive_name(type);
  if (is_unsigned(type.primitive)) {
    const std::uint64_t max = bits == 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << bits) - 1;
    if (ec == std::errc::result_out_of_range || magnitude > max || (negative && magnitude != 0)) {
      error = fmt::format("{} is out of range for {}", text, name);
      return std::nullopt;
    }
    return Scalar{magnitude};
  }
  const std::uint64_t max = (std::uint64_t{1} << (bits - 1)) - 1;
  if (ec == std::errc::result_out_of_range || magnitude > max + (negative ? 1 : 0)) {
    error = fmt::format("{} is out of range for {}", text, name);
    return std::nullopt;
  }
  // Negating as unsigned first keeps INT64_MIN defined.
  const std::uint64_t bits_value = negative ? ~magnitude + 1 : magnitude;
  return Scalar{static_cast<std::int64_t>(bits_value)};
}

std::optional<Scalar> parse_scalar(const Type& type, std::string_view text, std::string& error) {
  switch (type.primitive) {
    case Primitive::Bool:
      if (text == "true" || text == "True" || text == "1") return Scalar{true};
      if (text == "false" || text == "False" || text == "0") return Scalar{false};
      error = fmt::format("`{}` is not a bool (true, false, True, False, 1 or 0)", text);
      return std::nullopt;
    case Primitive::Float32:
    case Primitive::Float64: {
      if (!is_decimal(text)) {
        error = fmt::format("`{}` is not a decimal number", text);
        return std::nullopt;
      }
      const double value = std::strtod(std::string(text).c_str(), nullptr);
      const double max = type.primitive == Primitive::Float32 ? std::numeric_limits<float>::max()
                                                              : std::numeric_limits<double>::max();
      if (!std::isfinite(value) || std::fabs(value) > max) {
        error = fmt::format("{} is out of range for {}", text, primitive_name(type));
        return std::nullopt;
      }
      return Scalar{FloatLiteral{std::string(text)}};
    }
    case Primitive::String: {
      auto value = unquote(text, error);
      if (!value) return std::nullopt;
      if (type.string_capacity != 0 && value->size() > type.string_capacity) {
        error = fmt::format("string of {} bytes does not fit string<={}", value->size(),
                            type.string_capacity);
        return std::nullopt;
      }
      return Scalar{std::move(*value)};
    }
    case Primitive::Message:
      error = "nested messages take no default value";
      return std::nullopt;
    default:
      return parse_integer(type, text, error);
  }
}

// Splits "[a, 'b,c', d]" into its elements; commas inside quotes do not split.
std::optional<std::vector<std::string_view>> split_array(std::string_view text,
                                                         std::string& error) {
  if (text.size() < 2 || text.front() != '[' || text.back() != ']') {
    error = fmt::format("an array value is written [a, b, ...], not `{}`", text);
    return std::nullopt;
  }
  const auto inside = text.substr(1, text.size() - 2);
  std::vector<std::string_view> elements;
  if (trim(inside).empty()) return elements;
  std::size_t start = 0;
  char quote = 0;
  for (std::size_t i = 0; i <= inside.size(); ++i) {
    const char c = i < inside.size() ? inside[i] : ',';
    if (quote != 0) {
      if (c == '\\')
        ++i;
      else if (c == quote)
        quote = 0;
    } else if ((c == '"' || c == '\'') && trim(inside.substr(start, i - start)).empty()) {
      quote = c;
    } else if (c == ',') {
      const auto element = trim(inside.substr(start, i - start));
      if (element.empty()) {
        error = fmt::format("empty element in array value `{}`", text);
        return std::nullopt;
      }
      elements.push_back(element);
      start = i + 1;
    }
  }
  return elements;
}

// Parses a constant's value or a field's default; fills decl.values and decl.value_text.
bool parse_value(Declaration& decl, std::string_view text, std::string& error) {
  if (decl.type.shape == Shape::Single) {
    auto scalar = parse_scalar(decl.type, text, error);
    if (!scalar) return false;
    decl.values.push_back(std::move(*scalar));
    decl.value_text = std::string(text);
    return true;
  }
  if (decl.type.shape == Shape::Trailing) {
    error = "unbounded arrays take no default value: their elements live outside the message";
    return false;
  }
  const auto elements = split_array(text, error);
  if (!elements) return false;
  if (decl.type.shape == Shape::Fixed && elements->size() != decl.type.count) {
    error = fmt::format("default of `{}` has {} elements, needs {}", decl.name, elements->size(),
                        decl.type.count);
    return false;
  }
  if (decl.type.shape == Shape::Bounded && elements->size() > decl.type.count) {
    error = fmt::format("default of `{}` has {} elements, at most {} fit", decl.name,
                        elements->size(), decl.type.count);
    return false;
  }
  std::string normalised = "[";
  for (const auto element : *elements) {
    auto scalar = parse_scalar(decl.type, element, error);
    if (!scalar) return false;
    decl.values.push_back(std::move(*scalar));
    if (normalised.size() > 1) normalised += ", ";
    normalised += element;
  }
  decl.value_text = normalised + "]";
  return true;
}

// Parses one non-empty line without its comment.
std::optional<Declaration> parse_declaration(std::string_view line, std::string& error) {
  const auto type_end = line.find_first_of(" \t");
  if (type_end == std::string_view::npos) {
    error = fmt::format("expected `TYPE name`, found `{}`", line);
    return std::nullopt;
  }
  Declaration decl;
  auto type = parse_type(line.substr(0, type_end), error);
  if (!type) return std::nullopt;
  decl.type = std::move(*type);

  const auto rest = trim(line.substr(type_end));
  std::size_t name_end = 0;
  while (name_end < rest.size() && is_name_char(rest[name_end])) ++name_end;
  decl.name = std::string(rest.substr(0, name_end));
  if (decl.name.empty()) {
    error = fmt::format("expected a name after `{}`", line.substr(0, type_end));
    return std::nullopt;
  }
  const auto after_name = rest.substr(name_end);
  const auto value = trim(after_name);
  if (value.starts_with('=')) {
    decl.kind = Declaration::Kind::Constant;
  } else if (!value.empty() && after_name.front() != ' ' && after_name.front() != '\t') {
    error = fmt::format("unexpected `{}` after `{}`", after_name, decl.name);
    return std::nullopt;
  }

  if (decl.kind == Declaration::Kind::Constant) {
    if (!is_snake_case(decl.name, true)) {
      error = fmt::format("constant `{}` must be named in UPPER_SNAKE_CASE", decl.name);
      return std::nullopt;
    }
    if (decl.type.shape != Shape::Single || decl.type.primitive == Primitive::Message) {
      error = fmt::format("constant `{}` must have a primitive or string type", decl.name);
      return std::nullopt;
    }
    const auto constant_value = trim(value.substr(1));
    if (constant_value.empty()) {
      error = fmt::format("constant `{}` has no value", decl.name);
      return std::nullopt;
    }
    if (!parse_value(decl, constant_value, error)) return std::nullopt;
    return decl;
  }

  if (!is_snake_case(decl.name, false)) {
    error = fmt::format("field `{}` must be named in lower_snake_case (a-z, 0-9, single '_')",
                        decl.name);
    return std::nullopt;
  }
  if (kReservedFieldNames.contains(decl.name)) {
    error = fmt::format("field `{}` is a reserved word in C++; choose another name", decl.name);
    return std::nullopt;
  }
  if (decl.type.primitive == Primitive::String && decl.type.string_capacity == 0) {
    error = fmt::format(
        "field `{}`: messages live in shared memory, so strings need a bound: `string<=N`",
        decl.name);
    return std::nullopt;
  }
  if (!value.empty() && !parse_value(decl, value, error)) return std::nullopt;
  return decl;
}

}  // namespace

std::string Diagnostic::str() const {
  return fmt::format("{}:{}: error: {}", file, line, message);
}

bool MessageSpec::has_trailing() const {
  for (const auto& decl : declarations)
    if (decl.kind == Declaration::Kind::Field && decl.type.shape == Shape::Trailing) return true;
  return false;
}

MessageSpec parse_message(std::string name, std::string file, std::string_view text,
                          std::vector<Diagnostic>& errors) {
  MessageSpec spec{
      .name = std::move(name), .file = std::move(file), .comment = {}, .declarations = {}};
  auto report = [&](int line, std::string message) {
    errors.push_back({spec.file, line, std::move(message)});
  };
  std::map<std::string, int> declared_on;
  int line_number = 0;
  bool leading_comment = true;
  std::size_t position = 0;
  while (position <= text.size()) {
    auto end = text.find('\n', position);
    if (end == std::string_view::npos) end = text.size();
    const auto raw = text.substr(position, end - position);
    position = end + 1;
    ++line_number;

    const auto hash = comment_start(raw);
    const auto code = trim(raw.substr(0, hash));
    const auto comment =
        hash == std::string_view::npos ? std::string_view{} : trim(raw.substr(hash + 1));
    if (code.empty()) {
      if (leading_comment && hash != std::string_view::npos) {
        if (!spec.comment.empty()) spec.comment += '\n';
        spec.comment += comment;
      }
      continue;
    }
    leading_comment = false;

    std::string error;
    auto decl = parse_declaration(code, error);
    if (!decl) {
      report(line_number, std::move(error));
      continue;
    }
    decl->comment = std::string(comment);
    decl->line = line_number;
    if (const auto [it, fresh] = declared_on.emplace(decl->name, line_number); !fresh) {
      report(line_number,
             fmt::format("`{}` is already declared on line {}", decl->name, it->second));
      continue;
    }
    spec.declarations.push_back(std::move(*decl));
  }

  const Declaration* last_field = nullptr;
  for (const auto& decl : spec.declarations) {
    if (decl.kind != Declaration::Kind::Field) continue;
    if (last_field != nullptr && last_field->type.shape == Shape::Trailing) {
      report(last_field->line,
             fmt::format("unbounded array `{}` must be the last field: its elements are stored "
                         "after the message (use T[N] or T[<=N] elsewhere)",
                         last_field->name));
    }
    last_field = &decl;
  }
  if (last_field == nullptr && errors.empty()) {
    report(1, fmt::format("{} has no fields; a message needs at least one", spec.name));
  }
  return spec;
}

void check_package(std::vector<MessageSpec>& messages, std::string_view package,
                   std::vector<Diagnostic>& errors) {
  std::map<std::string, MessageSpec*, std::less<>> by_name;
  std::map<std::string, std::string, std::less<>> by_file_name;
  for (auto& spec : messages) {
    if (!is_camel_case(spec.name)) {
      errors.push_back(
          {spec.file, 1,
           fmt::format("message name `{}` (the file name) must be CamelCase", spec.name)});
      continue;
    }
    if (kReservedTypeNames.contains(spec.name)) {
      errors.push_back(
          {spec.file, 1,
           fmt::format("message name `{}` is taken by libs/msg (msg::{}); choose another name",
                       spec.name, spec.name)});
      continue;
    }
    const auto file_name = snake_case(spec.name);
    if (kReservedFileNames.contains(file_name)) {
      errors.push_back({spec.file, 1,
                        fmt::format("message name `{}` would generate {}.hpp, which libs/msg "
                                    "already has; choose another name",
                                    spec.name, file_name)});
      continue;
    }
    if (auto [it, fresh] = by_file_name.emplace(file_name, spec.name); !fresh) {
      errors.push_back({spec.file, 1,
                        fmt::format("`{}` and `{}` would both generate {}.hpp", it->second,
                                    spec.name, file_name)});
      continue;
    }
    by_name.emplace(spec.name, &spec);
  }

  for (auto& spec : messages) {
    for (auto& decl : spec.declarations) {
      if (decl.type.primitive != Primitive::Message) continue;
      auto report = [&](std::string message) {
        errors.push_back({spec.file, decl.line, std::move(message)});
      };
      if (!decl.type.package.empty() && decl.type.package != package) {
        report(fmt::format("unknown package `{}` in `{}/{}`: only {} messages are available",
                           decl.type.package, decl.type.package, decl.type.message, package));
        continue;
      }
      const auto nested = by_name.find(decl.type.message);
      if (nested == by_name.end()) {
        report(fmt::format("unknown type `{}` (no {}.msg in this package)", decl.type.message,
                           decl.type.message));
        continue;
      }
      if (nested->second->has_trailing()) {
        report(
            fmt::format("`{}` ends in an unbounded array, so it cannot be a field of another "
                        "message",
                        decl.type.message));
      }
    }
  }

  // A message that contains itself, directly or not, would have infinite size.
  enum class Mark { Unvisited, Visiting, Done };
  std::map<std::string, Mark, std::less<>> marks;
  std::function<bool(const MessageSpec&, std::vector<std::string>&)> visit =
      [&](const MessageSpec& spec, std::vector<std::string>& chain) {
        auto& mark = marks[spec.name];
        if (mark == Mark::Done) return true;
        chain.push_back(spec.name);
        if (mark == Mark::Visiting) return false;
        mark = Mark::Visiting;
        for (const auto& decl : spec.declarations) {
          if (decl.type.primitive != Primitive::Message) continue;
          const auto nested = by_name.find(decl.type.message);
          if (nested == by_name.end()) continue;
          if (!visit(*nested->second, chain)) return false;
        }
        chain.pop_back();
        mark = Mark::Done;
        return true;
      };
  for (const auto& spec : messages) {
    std::vector<std::string> chain;
    if (!by_name.contains(spec.name) || visit(spec, chain)) continue;
    // chain ends A -> ... -> A; report where the cycle's first message names the next.
    const auto first = std::find(chain.begin(), chain.end(), chain.back()) - chain.begin();
    std::string path;
    for (auto i = static_cast<std::size_t>(first); i < chain.size(); ++i)
      path += (path.empty() ? "" : " -> ") + chain[i];
    const MessageSpec& culprit = *by_name.at(chain[first]);
    int line = 1;
    for (const auto& decl : culprit.declarations)
      if (decl.type.primitive == Primitive::Message && decl.type.message == chain[first + 1]) {
        line = decl.line;
        break;
      }
    errors.push_back({culprit.file, line,
                      fmt::format("{} contains itself ({}), so it would have no finite size",
                                  culprit.name, path)});
    return;  // one cycle is enough to report; the others usually are the same one
  }
}

std::string snake_case(std::string_view camel_case) {
  // rosidl: an underscore before each capital that starts a word (followed by a lower-case
  // letter) or that follows a lower-case letter or digit: HTTPRequest -> http_request.
  std::string out;
  for (std::size_t i = 0; i < camel_case.size(); ++i) {
    const char c = camel_case[i];
    if (i > 0 && is_upper(c)) {
      const char before = camel_case[i - 1];
      const bool starts_word = i + 1 < camel_case.size() && is_lower(camel_case[i + 1]);
      if (starts_word || is_lower(before) || is_digit(before)) out += '_';
    }
    out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  return out;
}

}  // namespace tidal::msggen
