// Field types of messages that live in place in shared memory: no pointers, no heap.
// A bounded string or array keeps its capacity inline; a message's last field may be a
// TrailingArray whose elements follow the message, so one loaned slot holds everything.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string_view>

namespace tidal::msg {

// Where a message's trailing elements start: the first 64-byte boundary after the message.
// Messages are always placed at 64-byte aligned addresses (shared-memory slots, msg::Buffer).
inline constexpr std::size_t kTrailingAlign = 64;
constexpr std::size_t trailing_offset(std::size_t message_bytes) {
  return (message_bytes + kTrailingAlign - 1) / kTrailingAlign * kTrailingAlign;
}

// ROS 2 `string<=N`: up to N bytes, always NUL-terminated in place.
template <std::size_t N>
struct BoundedString {
  std::uint32_t size_ = 0;
  char data_[N + 1] = {};

  static constexpr std::size_t capacity() { return N; }
  std::string_view view() const { return {data_, size_}; }
  operator std::string_view() const { return view(); }
  // Keeps the first N bytes of `text`; returns false if it had to cut.
  bool assign(std::string_view text) {
    size_ = static_cast<std::uint32_t>(std::min(text.size(), N));
    std::memcpy(data_, text.data(), size_);
    data_[size_] = '\0';
    return text.size() <= N;
  }
  BoundedString& operator=(std::string_view text) {
    assign(text);
    return *this;
  }
  bool operator==(std::string_view other) const { return view() == other; }
};

// ROS 2 `T[<=N]`: up to N elements inline.
template <typename T, std::size_t N>
struct BoundedVector {
  std::uint32_t size_ = 0;
  T data_[N] = {};

  static constexpr std::size_t capacity() { return N; }
  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  T* data() { return data_; }
  const T* data() const { return data_; }
  T* begin() { return data_; }
  T* end() { return data_ + size_; }
  const T* begin() const { return data_; }
  const T* end() const { return data_ + size_; }
  T& operator[](std::size_t i) { return data_[i]; }
  const T& operator[](std::size_t i) const { return data_[i]; }
  // Returns false (and changes nothing) when n exceeds the capacity.
  bool resize(std::size_t n) {
    if (n > N) return false;
    size_ = static_cast<std::uint32_t>(n);
    return true;
  }
  bool push_back(const T& value) {
    if (size_ == N) return false;
    data_[size_++] = value;
    return true;
  }
};

// ROS 2 `T[]` as a message's last field. Its elements follow the message in the same
// memory; the capacity is fixed when the memory is allocated (Publisher options, Buffer).
// Must be the last member and 8-aligned so that sizeof(message) == offsetof(member) + 8.
template <typename T>
struct alignas(8) TrailingArray {
  std::uint32_t size_ = 0;
  std::uint32_t capacity_ = 0;

  using value_type = T;
  std::size_t size() const { return size_; }
  std::size_t capacity() const { return capacity_; }
  T* data() { return reinterpret_cast<T*>(first()); }
  const T* data() const { return reinterpret_cast<const T*>(first()); }
  std::span<T> span() { return {data(), size_}; }
  std::span<const T> span() const { return {data(), size_}; }
  T& operator[](std::size_t i) { return data()[i]; }
  const T& operator[](std::size_t i) const { return data()[i]; }
  // Returns false (and changes nothing) when n exceeds the capacity.
  bool resize(std::size_t n) {
    if (n > capacity_) return false;
    size_ = static_cast<std::uint32_t>(n);
    return true;
  }

 private:
  std::uintptr_t first() const {
    auto end = reinterpret_cast<std::uintptr_t>(this) + sizeof(*this);
    return (end + kTrailingAlign - 1) / kTrailingAlign * kTrailingAlign;
  }
};
static_assert(sizeof(TrailingArray<float>) == 8);

}  // namespace tidal::msg
