// A message of a type known only at run time (by name, from a log or the command line), in
// memory it owns: 64-byte aligned, with room for a trailing array of a chosen capacity.
#pragma once

#include <cstddef>
#include <memory>
#include <new>
#include <span>
#include <stdexcept>

#include "msg/descriptor.hpp"

namespace tidal::msg {

// Writes a default message of `type` (the .msg defaults; trailing elements zeroed or, for
// nested types, defaulted) with its trailing capacity_ set into `memory`: 64-byte aligned,
// type.bytes_with(trailing_capacity) bytes.
void construct_message(const Descriptor& type, void* memory, std::size_t trailing_capacity);

class Buffer {
 public:
  // A default message; trailing_capacity is ignored for types without a trailing array.
  explicit Buffer(const Descriptor& type, std::size_t trailing_capacity = 0);

  const Descriptor& type() const { return *type_; }
  std::size_t trailing_capacity() const { return trailing_capacity_; }
  // Bytes of the message with its trailing capacity: type().bytes_with(trailing_capacity()).
  std::size_t size() const { return size_; }
  void* data() { return memory_.get(); }
  const void* data() const { return memory_.get(); }

  // The message as its C++ type; throws std::invalid_argument if it is of another type.
  template <Message T>
  T& as() {
    check_type(T::descriptor());
    return *std::launder(reinterpret_cast<T*>(memory_.get()));
  }
  template <Message T>
  const T& as() const {
    check_type(T::descriptor());
    return *std::launder(reinterpret_cast<const T*>(memory_.get()));
  }

 private:
  struct AlignedDelete {
    void operator()(std::byte* memory) const;
  };
  void check_type(const Descriptor& wanted) const;

  const Descriptor* type_;
  std::size_t trailing_capacity_;
  std::size_t size_;
  std::unique_ptr<std::byte[], AlignedDelete> memory_;
};

}  // namespace tidal::msg
