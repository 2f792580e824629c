#include "msg/buffer.hpp"

#include <fmt/format.h>

#include <cstring>

#include "msg/field_memory.hpp"

namespace tidal::msg {

void construct_message(const Descriptor& type, void* memory, std::size_t trailing_capacity) {
  auto* message = static_cast<std::byte*>(memory);
  std::memcpy(message, type.default_message, type.size);
  const Field* trailing = type.trailing;
  if (trailing == nullptr) return;
  std::byte* member = message + trailing->offset;
  detail::store_u32(member + offsetof(TrailingArray<std::byte>, capacity_),
                    static_cast<std::uint32_t>(trailing_capacity));
  std::byte* elements = detail::trailing_elements(member);
  std::memset(message + type.size, 0, static_cast<std::size_t>(elements - (message + type.size)));
  if (trailing->primitive == Primitive::Message) {
    for (std::size_t i = 0; i < trailing_capacity; ++i)
      std::memcpy(elements + i * trailing->element_bytes, trailing->nested->default_message,
                  trailing->element_bytes);
  } else {
    std::memset(elements, 0, trailing_capacity * trailing->element_bytes);
  }
}

Buffer::Buffer(const Descriptor& type, std::size_t trailing_capacity)
    : type_(&type),
      trailing_capacity_(type.trailing != nullptr ? trailing_capacity : 0),
      size_(type.bytes_with(trailing_capacity_)),
      memory_(static_cast<std::byte*>(::operator new[](size_, std::align_val_t{kTrailingAlign}))) {
  construct_message(type, memory_.get(), trailing_capacity_);
}

void Buffer::AlignedDelete::operator()(std::byte* memory) const {
  ::operator delete[](memory, std::align_val_t{kTrailingAlign});
}

void Buffer::check_type(const Descriptor& wanted) const {
  if (&wanted != type_)
    throw std::invalid_argument(
        fmt::format("this Buffer holds a {}, not a {}", type_->type_name, wanted.type_name));
}

}  // namespace tidal::msg
