#include "msg/descriptor.hpp"

#include "msg/types.hpp"

namespace tidal::msg {

std::size_t Descriptor::bytes_with(std::size_t trailing_capacity) const {
  if (trailing == nullptr) return size;
  return trailing_offset(size) + trailing_capacity * trailing->element_bytes;
}

}  // namespace tidal::msg
