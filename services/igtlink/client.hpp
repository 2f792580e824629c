// One OpenIGTLink client of tidal-igtlink: the messages waiting for it, and its incoming stream
// read header by header. Nothing here blocks: the socket is non-blocking, and what it does not
// take now waits in a queue that holds at most one message per stream.
//
// Drop policy: a client that reads slower than the service sends gets the newest value of each
// stream, late: a queued message that has not started on the wire is replaced by the newer one
// of its stream (counted in replaced()); a message on the wire is always finished, so the
// stream stays whole. Its memory never grows past one message per stream and the one being sent.
// A Client belongs to one thread.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace tidal::services::igtlink {

// What is wrong with an OpenIGTLink header (58 bytes, network byte order), or empty when it is
// one: version 1 or 2 (OpenIGTLink 3's extended header, which its body size covers), a type
// name of printable ASCII, a device name of printable ASCII, a body of at most kMaxBodyBytes.
std::string header_problem(std::span<const std::byte, 58> header);

// Larger than any message Slicer sends (a 512³ float volume is 512 MiB): above, the header is
// taken for garbage rather than skipped for ever.
inline constexpr std::uint64_t kMaxBodyBytes = std::uint64_t(1) << 30;

// An incoming byte stream cut into messages by their headers; every body is skipped unread.
class IncomingStream {
 public:
  // Takes the next bytes as they came. Empty, or what is wrong with the header that ended the
  // stream (the rest of `bytes` is not looked at).
  std::string consume(std::span<const std::byte> bytes);
  std::uint64_t messages() const { return messages_; }  // headers read, bodies skipped
  const std::string& last_type() const { return last_type_; }

 private:
  std::array<std::byte, 58> header_{};
  std::size_t header_bytes_ = 0;
  std::uint64_t body_left_ = 0;
  std::uint64_t messages_ = 0;
  std::string last_type_;
};

// The streams a client is sent, each with its own slot in the queue.
enum class Stream : std::size_t { needle, breathing };
inline constexpr std::size_t kStreams = 2;

class Client {
 public:
  // Takes the socket (non-blocking) and closes it when destroyed. `peer`: "address:port".
  Client(int fd, std::string peer);
  ~Client();
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  // Queues one whole message, replacing one of the same stream that has not been sent yet.
  void queue(Stream stream, std::span<const std::byte> message);
  // Writes what the socket takes now. False: the connection failed (problem()).
  bool send_some();
  // Whether bytes wait for the socket to take them (poll for POLLOUT).
  bool has_unsent() const;
  // Reads what has arrived (at most 256 KiB, so that a flood does not hold up the others),
  // skipping every message. False: closed by the peer or garbage (problem()).
  bool receive_some();

  int fd() const { return fd_; }
  const std::string& peer() const { return peer_; }
  const std::string& problem() const { return problem_; }
  bool sent_garbage() const { return sent_garbage_; }  // the reason receive_some() failed
  std::uint64_t replaced() const { return replaced_; }
  std::uint64_t queued() const { return queued_; }
  const IncomingStream& incoming() const { return incoming_; }

 private:
  struct Pending {
    std::vector<std::byte> bytes;
    std::uint64_t order = 0;  // when it was queued, so that streams go out in order
    bool waiting = false;
  };
  bool take_next();

  int fd_;
  std::string peer_;
  std::vector<std::byte> sending_;  // the message on the wire
  std::size_t sent_ = 0;            // of sending_
  std::array<Pending, kStreams> pending_;
  std::uint64_t next_order_ = 0;
  IncomingStream incoming_;
  std::string problem_;
  bool sent_garbage_ = false;
  std::uint64_t replaced_ = 0;
  std::uint64_t queued_ = 0;
};

}  // namespace tidal::services::igtlink
