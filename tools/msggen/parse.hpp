// Reads messages/*.msg (ROS 2 .msg syntax) into a model the emitter walks, and checks
// everything that would make a message unusable in place in shared memory.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "msg/descriptor.hpp"

namespace tidal::msggen {

// One problem in one .msg file; str() is gcc style, so editors and CI logs link to it.
struct Diagnostic {
  std::string file;
  int line = 0;
  std::string message;

  std::string str() const;
};

struct Type {
  msg::Primitive primitive = msg::Primitive::Bool;
  std::string message;  // Primitive::Message: the nested type's short name, e.g. "Header"
  std::string package;  // Primitive::Message: the package as written ("" when none)
  std::uint32_t string_capacity = 0;  // N of string<=N; 0 for an unbounded string
  msg::Shape shape = msg::Shape::Single;
  std::uint32_t count = 0;  // N of T[N] and T[<=N]
};

struct FloatLiteral {
  std::string text;  // validated decimal text, valid C++ as written
};
// One element of a constant's value or of a field's default value, already range-checked.
using Scalar = std::variant<bool, std::int64_t, std::uint64_t, FloatLiteral, std::string>;

struct Declaration {
  enum class Kind { Field, Constant };
  Kind kind = Kind::Field;
  Type type;
  std::string name;
  std::optional<std::string> value_text;  // the constant's value or the default, normalised
  std::vector<Scalar> values;             // value_text parsed; one element unless an array
  std::string comment;                    // the comment on the same line, without '#'
  int line = 0;
};

struct MessageSpec {
  std::string name;                       // "SurrogateSample", the file's stem
  std::string file;                       // as given on the command line, for diagnostics
  std::string comment;                    // the comment lines before the first declaration
  std::vector<Declaration> declarations;  // in the order written

  bool has_trailing() const;
};

// Parses the text of `file`, a message named `name`. Problems are appended to `errors`;
// the returned spec holds every declaration that could be read.
MessageSpec parse_message(std::string name, std::string file, std::string_view text,
                          std::vector<Diagnostic>& errors);

// Checks what needs every message of the package: nested types exist (in `package`), are not
// recursive and do not end in an unbounded array; file names are usable as C++ names.
void check_package(std::vector<MessageSpec>& messages, std::string_view package,
                   std::vector<Diagnostic>& errors);

// "SurrogateSample" -> "surrogate_sample", the rule rosidl uses for file names.
std::string snake_case(std::string_view camel_case);

}  // namespace tidal::msggen
