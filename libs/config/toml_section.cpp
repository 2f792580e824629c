#include "config/toml_section.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>

namespace tidal::config {

std::string_view type_name(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a number";
    case toml::node_type::boolean:
      return "a boolean";
    case toml::node_type::array:
      return "an array";
    case toml::node_type::table:
      return "a table";
    default:
      return "a date or time";
  }
}

std::string where(const std::filesystem::path& file, const toml::source_region& region) {
  if (region.begin.line == 0) return fmt::format("{}", file.string());
  return fmt::format("{}:{}:{}", file.string(), region.begin.line, region.begin.column);
}

toml::table read_file(const std::filesystem::path& file, std::string_view remedy) {
  try {
    return toml::parse_file(file.string());
  } catch (const toml::parse_error& error) {
    std::error_code missing;
    if (!std::filesystem::exists(file, missing))
      throw ConfigError(fmt::format("{}: no such file: {}", file.string(), remedy));
    throw ConfigError(fmt::format("{}: {}", where(file, error.source()), error.description()));
  }
}

Section::Section(const std::filesystem::path& file, const toml::table& table, std::string name,
                 std::vector<std::string> known)
    : file_(file), table_(table), name_(std::move(name)), known_(std::move(known)) {
  for (auto&& [key, node] : table_) {
    if (std::find(known_.begin(), known_.end(), key.str()) == known_.end())
      throw ConfigError(fmt::format("{}: {}key \"{}\" is unknown (known: {})",
                                    where(file_, key.source()), heading(), key.str(),
                                    fmt::join(known_, ", ")));
  }
}

// "[device] " before a key of that table; nothing before a top-level key.
std::string Section::heading() const {
  return name_.empty() ? "" : "[" + name_ + "] ";
}

void Section::fail(std::string_view key, const std::string& what) const {
  const toml::node* node = table_.get(key);
  throw ConfigError(fmt::format("{}: {}key \"{}\" {}",
                                where(file_, node ? node->source() : table_.source()), heading(),
                                key, what));
}

void Section::fail_table(const std::string& what) const {
  throw ConfigError(fmt::format("{}: {}{}", where(file_, table_.source()), heading(), what));
}

std::string Section::text(std::string_view key, std::string fallback) const {
  const toml::node* node = table_.get(key);
  if (!node) return fallback;
  if (!node->is_string()) fail(key, fmt::format("must be a string, not {}", type_name(*node)));
  return std::string(*node->value<std::string_view>());
}

std::string Section::name(std::string_view key, std::string fallback,
                          std::string_view example) const {
  std::string value = text(key, std::move(fallback));
  if (value.empty()) fail(key, fmt::format("is empty: give e.g. {} = {}", key, example));
  return value;
}

std::string Section::required_text(std::string_view key, std::string_view example) const {
  if (!has(key)) fail(key, fmt::format("is missing: add e.g. {} = {}", key, example));
  return name(key, {}, example);
}

std::string Section::choice(std::string_view key, std::string fallback,
                            const std::vector<std::string>& choices) const {
  std::string value = text(key, fallback);
  if (std::find(choices.begin(), choices.end(), value) == choices.end())
    fail(key, fmt::format("is \"{}\": give one of {}", value, fmt::join(choices, ", ")));
  return value;
}

double Section::number(std::string_view key, double fallback, double min, double max) const {
  const toml::node* node = table_.get(key);
  if (!node) return fallback;
  if (!node->is_number()) fail(key, fmt::format("must be a number, not {}", type_name(*node)));
  const double value = *node->value<double>();
  if (!(value >= min && value <= max))
    fail(key, fmt::format("is {}: give {} … {}", value, min, max));
  return value;
}

std::int64_t Section::integer(std::string_view key, std::int64_t fallback, std::int64_t min,
                              std::int64_t max) const {
  const toml::node* node = table_.get(key);
  if (!node) return fallback;
  if (!node->is_integer()) fail(key, fmt::format("must be an integer, not {}", type_name(*node)));
  const std::int64_t value = *node->value<std::int64_t>();
  if (value < min || value > max) fail(key, fmt::format("is {}: give {} … {}", value, min, max));
  return value;
}

bool Section::boolean(std::string_view key, bool fallback) const {
  const toml::node* node = table_.get(key);
  if (!node) return fallback;
  if (!node->is_boolean())
    fail(key, fmt::format("must be true or false, not {}", type_name(*node)));
  return *node->value<bool>();
}

std::pair<double, double> Section::range(std::string_view key,
                                         std::pair<double, double> fallback) const {
  const toml::node* node = table_.get(key);
  if (!node) return fallback;
  const toml::array* array = node->as_array();
  if (!array || array->size() != 2 || !(*array)[0].is_number() || !(*array)[1].is_number())
    fail(key, "must be two numbers [min, max], e.g. [-500, 3000]");
  const double min = *(*array)[0].value<double>(), max = *(*array)[1].value<double>();
  if (!(min < max)) fail(key, fmt::format("is [{}, {}]: min must be below max", min, max));
  return {min, max};
}

std::vector<std::int64_t> Section::integers(std::string_view key, std::size_t count,
                                            std::int64_t min, std::int64_t max,
                                            std::string_view example) const {
  const toml::array* array = table_.get(key)->as_array();
  std::vector<std::int64_t> values;
  if (array && array->size() == count)
    for (const toml::node& element : *array)
      if (element.is_integer() && *element.value<std::int64_t>() >= min &&
          *element.value<std::int64_t>() <= max)
        values.push_back(*element.value<std::int64_t>());
  if (values.size() != count)
    fail(key, fmt::format("must be {} integers {} … {}, e.g. {}", count, min, max, example));
  return values;
}

std::vector<std::string> Section::texts(std::string_view key, std::string_view example) const {
  const toml::node* node = table_.get(key);
  if (!node) return {};
  const toml::array* array = node->as_array();
  std::vector<std::string> values;
  if (array)
    for (const toml::node& element : *array)
      if (element.is_string() && !element.value<std::string_view>()->empty())
        values.emplace_back(*element.value<std::string_view>());
  if (!array || values.size() != array->size())
    fail(key, fmt::format("must be an array of non-empty strings, e.g. {} = {}", key, example));
  return values;
}

std::vector<double> Section::numbers(std::string_view key, std::size_t count, double min,
                                     double max, std::string_view example) const {
  const toml::node* node = table_.get(key);
  const toml::array* array = node ? node->as_array() : nullptr;
  std::vector<double> values;
  if (array && array->size() == count)
    for (const toml::node& element : *array)
      if (element.is_number() && *element.value<double>() >= min && *element.value<double>() <= max)
        values.push_back(*element.value<double>());
  if (values.size() != count)
    fail(key,
         fmt::format("must be {} numbers {} … {}, e.g. {} = {}", count, min, max, key, example));
  return values;
}

const toml::table* Section::table(std::string_view key) const {
  const toml::node* node = table_.get(key);
  if (!node) return nullptr;
  if (!node->is_table())
    fail(key, fmt::format("must be a table ([{}.{}]), not {}", name_, key, type_name(*node)));
  return node->as_table();
}

}  // namespace tidal::config
