// Reading TOML configuration files whose every error names the file, line and column, the
// table and key, and what to write instead:
//
//   const toml::table root = config::read_file(path, "give the station's spirometry TOML");
//   const config::Section device(path, *root["device"].as_table(), "device", {"backend", "port"});
//   const int port = int(device.integer("port", 502, 1, 65535));  // throws ConfigError
//
// Everything here throws ConfigError and nothing else; a Section refers to the file name and
// the table it was given, which must outlive it.
#pragma once

#include <toml++/toml.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "base/error.hpp"

namespace tidal::config {

// A configuration that cannot be used: "FILE:LINE:COLUMN: [table] key ...: what to do".
struct ConfigError : Error {
  using Error::Error;
};

// "FILE:LINE:COLUMN", or "FILE" where the region has no position.
std::string where(const std::filesystem::path& file, const toml::source_region& region);

// What a TOML value is, for errors: "a string", "an integer", "a number", "a table", ...
std::string_view type_name(const toml::node& node);

// The whole file, parsed. A missing file is "FILE: no such file: <remedy>"; a syntax error
// names its line and column.
toml::table read_file(const std::filesystem::path& file, std::string_view remedy);

// One table of a file: typed look-ups that name the file, line and key when they fail, and a
// check at construction that the table holds no key outside `known`.
class Section {
 public:
  Section(const std::filesystem::path& file, const toml::table& table, std::string name,
          std::vector<std::string> known);

  [[noreturn]] void fail(std::string_view key, const std::string& what) const;
  [[noreturn]] void fail_table(const std::string& what) const;

  bool has(std::string_view key) const { return table_.contains(key); }
  std::string text(std::string_view key, std::string fallback) const;
  // A name that must not be empty (a host, a port, a device path).
  std::string name(std::string_view key, std::string fallback, std::string_view example) const;
  std::string required_text(std::string_view key, std::string_view example) const;
  // A text that must be one of `choices`.
  std::string choice(std::string_view key, std::string fallback,
                     const std::vector<std::string>& choices) const;
  double number(std::string_view key, double fallback, double min, double max) const;
  std::int64_t integer(std::string_view key, std::int64_t fallback, std::int64_t min,
                       std::int64_t max) const;
  bool boolean(std::string_view key, bool fallback) const;
  // A [min, max] pair of numbers.
  std::pair<double, double> range(std::string_view key, std::pair<double, double> fallback) const;
  // An array of `count` integers, each in [min, max].
  std::vector<std::int64_t> integers(std::string_view key, std::size_t count, std::int64_t min,
                                     std::int64_t max, std::string_view example) const;
  // An array of non-empty strings (host names, addresses); empty when the key is missing.
  std::vector<std::string> texts(std::string_view key, std::string_view example) const;
  // An array of `count` numbers, each in [min, max] (a point, a 3×3 matrix row-major).
  std::vector<double> numbers(std::string_view key, std::size_t count, double min, double max,
                              std::string_view example) const;
  // The sub-table `key`, nullptr when there is none.
  const toml::table* table(std::string_view key) const;
  const std::string& name() const { return name_; }
  const toml::table& raw() const { return table_; }

 private:
  std::string heading() const;
  const std::filesystem::path& file_;
  const toml::table& table_;
  std::string name_;
  std::vector<std::string> known_;
};

}  // namespace tidal::config
