#include "services/igtlink/client.hpp"

#include <fmt/format.h>
#include <sys/socket.h>
#include <unistd.h>

#include <igtl_header.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <optional>

namespace tidal::services::igtlink {

static_assert(IGTL_HEADER_SIZE == 58 && sizeof(igtl_header) == 58);

namespace {

// The text of a fixed-size, NUL-padded name field, or nothing when a byte before its first NUL
// is not printable ASCII.
std::optional<std::string> field_text(const char* field, std::size_t size) {
  std::string text(field, strnlen(field, size));
  if (!std::all_of(text.begin(), text.end(), [](char c) { return c >= ' ' && c < 0x7f; }))
    return std::nullopt;
  return text;
}

}  // namespace

std::string header_problem(std::span<const std::byte, 58> bytes) {
  igtl_header header;
  std::memcpy(&header, bytes.data(), sizeof header);
  igtl_header_convert_byte_order(&header);
  // Copies: the struct is packed, and a reference to its fields (fmt takes them so) is misaligned.
  const std::uint16_t version = header.version;
  const std::uint64_t body_size = header.body_size;
  if (version != 1 && version != 2)
    return fmt::format("header version {} (OpenIGTLink has 1 and 2)", version);
  const std::optional<std::string> type = field_text(header.name, sizeof header.name);
  if (!type || type->empty()) return "a message type that is not a name of printable ASCII";
  if (!field_text(header.device_name, sizeof header.device_name))
    return fmt::format("a {} message whose device name is not printable ASCII", *type);
  if (body_size > kMaxBodyBytes)
    return fmt::format("a {} message of {} bytes (at most {} are taken)", *type, body_size,
                       kMaxBodyBytes);
  return {};
}

std::string IncomingStream::consume(std::span<const std::byte> bytes) {
  while (!bytes.empty()) {
    if (body_left_ > 0) {
      const std::size_t skipped = std::size_t(std::min<std::uint64_t>(body_left_, bytes.size()));
      body_left_ -= skipped;
      bytes = bytes.subspan(skipped);
      continue;
    }
    const std::size_t taken = std::min(header_.size() - header_bytes_, bytes.size());
    std::memcpy(header_.data() + header_bytes_, bytes.data(), taken);
    header_bytes_ += taken;
    bytes = bytes.subspan(taken);
    if (header_bytes_ < header_.size()) break;
    header_bytes_ = 0;
    if (std::string problem = header_problem(header_); !problem.empty()) return problem;
    igtl_header header;
    std::memcpy(&header, header_.data(), sizeof header);
    igtl_header_convert_byte_order(&header);
    body_left_ = header.body_size;
    last_type_.assign(header.name, strnlen(header.name, sizeof header.name));
    ++messages_;
  }
  return {};
}

Client::Client(int fd, std::string peer) : fd_(fd), peer_(std::move(peer)) {}

Client::~Client() {
  ::close(fd_);
}

void Client::queue(Stream stream, std::span<const std::byte> message) {
  Pending& pending = pending_[std::size_t(stream)];
  if (pending.waiting) ++replaced_;
  pending.bytes.assign(message.begin(), message.end());  // keeps its capacity: no allocation
  pending.order = next_order_++;
  pending.waiting = true;
  ++queued_;
}

bool Client::has_unsent() const {
  return sent_ < sending_.size() ||
         std::any_of(pending_.begin(), pending_.end(), [](const Pending& p) { return p.waiting; });
}

// Moves the oldest waiting message onto the wire; false when none waits.
bool Client::take_next() {
  Pending* oldest = nullptr;
  for (Pending& p : pending_)
    if (p.waiting && (!oldest || p.order < oldest->order)) oldest = &p;
  if (!oldest) return false;
  std::swap(sending_, oldest->bytes);  // the buffers trade places: no copy, no allocation
  oldest->waiting = false;
  sent_ = 0;
  return true;
}

bool Client::send_some() {
  while (sent_ < sending_.size() || take_next()) {
    const ssize_t n =
        ::send(fd_, sending_.data() + sent_, sending_.size() - sent_, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      sent_ += std::size_t(n);
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      return true;
    } else {
      problem_ = fmt::format("sending failed: {}", std::strerror(errno));
      return false;
    }
  }
  return true;
}

bool Client::receive_some() {
  std::byte buffer[16384];
  for (int read = 0; read < 16; ++read) {
    const ssize_t n = ::recv(fd_, buffer, sizeof buffer, MSG_DONTWAIT);
    if (n == 0) {
      problem_ = "closed the connection";
      return false;
    }
    if (n < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) return true;
      problem_ = fmt::format("receiving failed: {}", std::strerror(errno));
      return false;
    }
    if (std::string problem = incoming_.consume({buffer, std::size_t(n)}); !problem.empty()) {
      problem_ = "sent garbage: " + problem;
      sent_garbage_ = true;
      return false;
    }
  }
  return true;
}

}  // namespace tidal::services::igtlink
