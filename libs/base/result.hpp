// A value, or why there is none: the one status shape for paths that must not throw (a device
// read per sample, a hot loop). The shape of C++23's std::expected<T, std::string>, which
// GCC 12 in C++20 lacks:
//
//   Result<std::size_t> read_report(std::span<std::uint8_t> report) {
//     const int count = hid_read(device, report.data(), report.size());
//     if (count < 0) return Failed{fmt::format("hid {}: read failed ({})", name, why)};
//     return std::size_t(count);
//   }
//
//   const Result<std::size_t> bytes = transport.read_report(report);
//   if (!bytes) return Failed{bytes.error()};  // passed on, or acted on (reconnect, flag)
//   use(*bytes);
//
// A success costs what T costs (no allocation of its own); a failure carries a message in the
// words a tidal::Error would use (base/error.hpp). Status is Result<void>.
#pragma once

#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>

namespace tidal {

// The failure a Result holds: what failed, where, and what to do.
struct Failed {
  std::string message;
};

template <typename T>
class [[nodiscard]] Result {
 public:
  // From anything T is made of: `return value;`, `return std::nullopt;` for an optional T.
  template <typename U = T>
  requires(std::is_constructible_v<T, U&&> && !std::is_same_v<std::remove_cvref_t<U>, Result> &&
           !std::is_same_v<std::remove_cvref_t<U>, Failed>) Result(U&& value)
      : state_(std::in_place_index<0>, std::forward<U>(value)) {}
  Result(Failed failed) : state_(std::in_place_index<1>, std::move(failed.message)) {}

  bool has_value() const { return state_.index() == 0; }
  explicit operator bool() const { return has_value(); }
  // The value; only when has_value() (like std::expected's operator*).
  T& operator*() & { return *std::get_if<0>(&state_); }
  const T& operator*() const& { return *std::get_if<0>(&state_); }
  T* operator->() { return std::get_if<0>(&state_); }
  const T* operator->() const { return std::get_if<0>(&state_); }
  // The message; only when !has_value().
  const std::string& error() const { return *std::get_if<1>(&state_); }

 private:
  std::variant<T, std::string> state_;
};

// Success, or why not.
template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(Failed failed) : error_(std::move(failed.message)) {}

  bool has_value() const { return !error_; }
  explicit operator bool() const { return has_value(); }
  const std::string& error() const { return *error_; }

 private:
  std::optional<std::string> error_;
};

using Status = Result<void>;

}  // namespace tidal
