// The OpenIGTLink server (services/igtlink/README.md): the needle on /haptics/needle as the
// TRANSFORM NeedleToReference and the breathing surrogate on /breathing/surrogate as the STRING
// BreathingState, to every connected client (3D Slicer's OpenIGTLinkIF, PLUS-style names), at
// most rate_hz of each a second. Incoming messages are skipped by their body size; a client
// whose header is not OpenIGTLink is dropped alone.
//
//   IgtlinkService service(load_config("igtlink.toml"));   // listens now; throws IgtlinkError
//   service.run(stop_requested);
//
// One thread does everything: the bus is read with latest() (never blocks), sockets are
// non-blocking, and a slow client only loses older values (client.hpp's drop policy), so no
// client can hold up the bus reading or the other clients. An IgtlinkService belongs to one
// thread; only its constructor throws.
#pragma once

#include <poll.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "base/error.hpp"
#include "bus/subscriber.hpp"
#include "msg/needle_state.hpp"
#include "msg/surrogate_sample.hpp"
#include "services/igtlink/client.hpp"
#include "services/igtlink/config.hpp"
#include "services/igtlink/messages.hpp"

namespace tidal::services::igtlink {

// The server cannot start (the address, the port): the message says what to do.
struct IgtlinkError : Error {
  using Error::Error;
};

struct IgtlinkCounters {
  std::uint64_t clients = 0;          // accepted
  std::uint64_t refused = 0;          // beyond max_clients: closed at once
  std::uint64_t garbage = 0;          // dropped for a header that is not OpenIGTLink
  std::uint64_t needle_messages = 0;  // TRANSFORMs packed (each sent to every client)
  std::uint64_t breathing_messages = 0;
  std::uint64_t not_finite = 0;  // needle states with a NaN or zero direction: not sent
  std::uint64_t replaced = 0;    // queued messages a newer one replaced (slow clients)
  std::uint64_t skipped = 0;     // incoming messages skipped
};

class IgtlinkService {
 public:
  // Subscribes to the topics and listens. Throws IgtlinkError when the address does not
  // resolve or the port is taken.
  explicit IgtlinkService(IgtlinkConfig config);
  ~IgtlinkService();
  IgtlinkService(const IgtlinkService&) = delete;
  IgtlinkService& operator=(const IgtlinkService&) = delete;

  // Serves until `stop` is set; sees it within 100 ms.
  void run(const std::atomic<bool>& stop);

  // The port it listens on (config.port, or the one the system chose for 0).
  int port() const { return port_; }
  // "0.0.0.0:18944"
  std::string endpoint() const;
  IgtlinkCounters counters() const;

 private:
  void read_topics();
  void broadcast(Stream stream, std::span<const std::byte> message);
  void accept_clients();
  void serve_clients();
  void drop(std::size_t index, const std::string& why);

  IgtlinkConfig config_;
  int listener_ = -1;
  int port_ = 0;
  bus::Subscriber<msg::NeedleState> needle_;
  bus::Subscriber<msg::SurrogateSample> surrogate_;
  std::uint64_t needle_seen_ = 0, needle_seen_ns_ = 0;  // seq and publish time last sent
  std::uint64_t surrogate_seen_ = 0, surrogate_seen_ns_ = 0;
  MessagePacker packer_;
  std::string text_;
  std::array<std::vector<std::byte>, kStreams> latest_;  // for a client that connects later
  std::vector<std::unique_ptr<Client>> clients_;
  std::vector<pollfd> polled_;
  IgtlinkCounters counters_;  // replaced and skipped: of the clients gone (counters() adds)
  bool needle_unreadable_ = false, surrogate_unreadable_ = false;  // said so on stderr
};

}  // namespace tidal::services::igtlink
