// Checks that every Tidal executable uses for its flags, as CLI11 validators: a value that
// cannot be right is refused while parsing (exit 2, the flag named), never used or changed.
//
//   app.add_option("--rate", rate_hz)->check(program::number_in(1e-9, 1e6));
//   app.add_option("--count", count)->check(program::integer_in(1, program::kNoLimit));
//   app.add_option("--out", out)->check(program::file_ending({".vdb"}));
//   app.add_option("--topic", topic)->check(program::topic_name());
//
// CLI11's own Range and PositiveNumber let "nan" through, and an unsigned option takes "-1"
// as 18446744073709551615; these do neither. Header only, no state.
#pragma once

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "bus/names.hpp"

namespace tidal::program {

inline constexpr std::int64_t kNoLimit = std::numeric_limits<std::int64_t>::max();

// A finite number in [min, max].
inline CLI::Validator number_in(double min, double max) {
  return CLI::Validator(
      [min, max](std::string& text) -> std::string {
        double value = 0;
        const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
        if (error == std::errc() && end == text.data() + text.size() && std::isfinite(value) &&
            value >= min && value <= max)
          return {};
        return fmt::format("is {}: give a number {:g} … {:g}", text, min, max);
      },
      fmt::format("NUMBER in [{:g}, {:g}]", min, max));
}

// A finite number above `low` (not equal to it) and at most `max`: a spacing, a tolerance.
inline CLI::Validator number_above(double low, double max) {
  return CLI::Validator(
      [low, max](std::string& text) -> std::string {
        double value = 0;
        const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
        if (error == std::errc() && end == text.data() + text.size() && std::isfinite(value) &&
            value > low && value <= max)
          return {};
        return fmt::format("is {}: give a number above {:g}, at most {:g}", text, low, max);
      },
      fmt::format("NUMBER in ({:g}, {:g}]", low, max));
}

// A whole number in [min, max], in decimal.
inline CLI::Validator integer_in(std::int64_t min, std::int64_t max) {
  const std::string range =
      max == kNoLimit ? fmt::format("{} or more", min) : fmt::format("{} … {}", min, max);
  return CLI::Validator(
      [min, max, range](std::string& text) -> std::string {
        std::int64_t value = 0;
        const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
        if (error == std::errc() && end == text.data() + text.size() && value >= min &&
            value <= max)
          return {};
        return fmt::format("is {}: give a whole number {}", text, range);
      },
      fmt::format("INTEGER {}", range));
}

// A topic name (bus::topic_error): "/breathing/surrogate".
inline CLI::Validator topic_name() {
  return CLI::Validator([](std::string& text) { return bus::topic_error(text); }, "TOPIC");
}

// A file name that ends in one of `endings`, e.g. {".vdb"} for a patient package.
inline CLI::Validator file_ending(std::vector<std::string> endings) {
  std::string listed;  // ".nii.gz, .nii, .mha or .mhd"
  for (std::size_t n = 0; n < endings.size(); ++n)
    listed += (n == 0 ? "" : n + 1 == endings.size() ? " or " : ", ") + endings[n];
  return CLI::Validator(
      [endings, listed](std::string& text) -> std::string {
        for (const std::string& ending : endings)
          if (text.size() > ending.size() && text.ends_with(ending)) return {};
        return fmt::format("is {}: give a file name ending in {}", text, listed);
      },
      fmt::format("FILE ({})", listed));
}

}  // namespace tidal::program
