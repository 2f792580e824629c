#include "launch/substitution.hpp"

#include <fmt/format.h>

#include <cstdlib>
#include <vector>

namespace tidal::launch {
namespace {

std::string names_of(const Arguments& args) {
  std::string names;
  for (const auto& [name, value] : args) {
    if (!names.empty()) names += ", ";
    names += name;
  }
  return names.empty() ? "none" : names;
}

Result<std::string> value_of(std::string_view reference, const Arguments& args) {
  if (reference.starts_with("env:")) {
    std::string_view name = reference.substr(4);
    std::string_view fallback;
    bool has_fallback = false;
    if (const std::size_t dash = name.find(":-"); dash != std::string_view::npos) {
      fallback = name.substr(dash + 2);
      name = name.substr(0, dash);
      has_fallback = true;
    }
    const char* value = std::getenv(std::string(name).c_str());
    if (value != nullptr && (*value != '\0' || !has_fallback)) return std::string(value);
    if (has_fallback) return std::string(fallback);
    return Failed{
        fmt::format("${{env:{}}}: the environment variable {} is not set: set it, or "
                    "give a fallback as ${{env:{}:-VALUE}}",
                    name, name, name)};
  }
  if (const auto found = args.find(reference); found != args.end()) return found->second;
  return Failed{fmt::format("${{{}}}: no argument '{}' (arguments: {}): declare it in [args]",
                            reference, reference, names_of(args))};
}

}  // namespace

Result<std::string> substitute(std::string_view text, const Arguments& args) {
  std::string out;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '$') {
      out += text[i];
    } else if (i + 1 < text.size() && text[i + 1] == '$') {
      out += '$';
      ++i;
    } else if (i + 1 < text.size() && text[i + 1] == '{') {
      const std::size_t close = text.find('}', i + 2);
      if (close == std::string_view::npos)
        return Failed{fmt::format("'{}' has a '${{' without its '}}' (write $$ for a '$')", text)};
      Result<std::string> value = value_of(text.substr(i + 2, close - i - 2), args);
      if (!value) return value;
      out += *value;
      i = close;
    } else {
      out += '$';
    }
  }
  return out;
}

Result<bool> truth_of(std::string_view text) {
  for (const std::string_view op : {" == ", " != "}) {
    if (const std::size_t at = text.find(op); at != std::string_view::npos)
      return (text.substr(0, at) == text.substr(at + op.size())) == (op == " == ");
  }
  for (const char* yes : {"true", "1", "yes"})
    if (text == yes) return true;
  for (const char* no : {"false", "0", "no", ""})
    if (text == no) return false;
  return Failed{fmt::format("is \"{}\": give true or false", text)};
}

}  // namespace tidal::launch
