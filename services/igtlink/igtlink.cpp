#include "services/igtlink/igtlink.hpp"

#include <fmt/format.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

namespace tidal::services::igtlink {

namespace {

using Clock = std::chrono::steady_clock;

// The kernel's send buffer for each client (it doubles it): small, so that a slow client's
// backlog is this much plus our queue, a few hundred messages, not the seconds of transforms
// that the kernel's own growth to 4 MiB would hold back.
constexpr int kSendBufferBytes = 16384;

// "address:port" of a socket address, "[address]:port" for IPv6.
std::string endpoint_of(const sockaddr* address, socklen_t size) {
  char host[NI_MAXHOST], service[NI_MAXSERV];
  if (::getnameinfo(address, size, host, sizeof host, service, sizeof service,
                    NI_NUMERICHOST | NI_NUMERICSERV) != 0)
    return "?";
  return address->sa_family == AF_INET6 ? fmt::format("[{}]:{}", host, service)
                                        : fmt::format("{}:{}", host, service);
}

// A listening, non-blocking socket on the configured address and port.
int listen_on(const IgtlinkConfig& config) {
  const std::string where =
      fmt::format("{}: address \"{}\", port {}", config.file.string(), config.address, config.port);
  addrinfo hints{};
  hints.ai_flags = AI_PASSIVE;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (const int rc = ::getaddrinfo(config.address.c_str(), std::to_string(config.port).c_str(),
                                   &hints, &found);
      rc != 0)
    throw IgtlinkError(
        fmt::format("{}: {}: give an address of this machine, e.g. \"0.0.0.0\" "
                    "(every interface) or \"127.0.0.1\"",
                    where, ::gai_strerror(rc)));
  std::unique_ptr<addrinfo, decltype(&::freeaddrinfo)> addresses(found, ::freeaddrinfo);
  const int fd = ::socket(found->ai_family, found->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) throw IgtlinkError(fmt::format("{}: socket: {}", where, std::strerror(errno)));
  const int on = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &on, sizeof on);  // a restart takes the port back
  if (::bind(fd, found->ai_addr, found->ai_addrlen) != 0 || ::listen(fd, 16) != 0) {
    const int error = errno;
    ::close(fd);
    throw IgtlinkError(fmt::format(
        "{}: cannot listen: {}: {}", where, std::strerror(error),
        error == EADDRINUSE ? "another server has that port (Slicer's own OpenIGTLinkIF server, "
                              "another tidal-igtlink): stop it, or set another port"
                            : "give an address of this machine, or a port above 1023"));
  }
  return fd;
}

int bound_port(int fd) {
  sockaddr_storage address{};
  socklen_t size = sizeof address;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &size);
  return address.ss_family == AF_INET6
             ? ntohs(reinterpret_cast<const sockaddr_in6*>(&address)->sin6_port)
             : ntohs(reinterpret_cast<const sockaddr_in*>(&address)->sin_port);
}

// Says once that a topic cannot be read (another type on it, a broken file), and again if it
// was readable in between; the subscriber keeps looking, in case a right publisher replaces it.
template <typename T>
void report_unreadable(const bus::Subscriber<T>& topic, bool& said) {
  const bool unreadable = topic.status() == bus::SubscriberStatus::SchemaMismatch ||
                          topic.status() == bus::SubscriberStatus::Broken;
  if (unreadable && !said)
    fmt::print(stderr, "tidal-igtlink: cannot read {}: {}\n", topic.topic(), topic.error());
  said = unreadable;
}

}  // namespace

IgtlinkService::IgtlinkService(IgtlinkConfig config)
    : config_(std::move(config)),
      listener_(listen_on(config_)),
      port_(bound_port(listener_)),
      needle_(config_.needle_topic),
      surrogate_(config_.surrogate_topic) {}

IgtlinkService::~IgtlinkService() {
  ::close(listener_);
}

std::string IgtlinkService::endpoint() const {
  return config_.address.find(':') != std::string::npos
             ? fmt::format("[{}]:{}", config_.address, port_)
             : fmt::format("{}:{}", config_.address, port_);
}

IgtlinkCounters IgtlinkService::counters() const {
  IgtlinkCounters counters = counters_;
  for (const auto& client : clients_) {
    counters.replaced += client->replaced();
    counters.skipped += client->incoming().messages();
  }
  return counters;
}

void IgtlinkService::run(const std::atomic<bool>& stop) {
  const auto period = std::chrono::nanoseconds(std::int64_t(1e9 / config_.rate_hz));
  auto next_read = Clock::now();
  while (!stop) {
    auto now = Clock::now();
    if (now >= next_read) {
      read_topics();
      next_read += period;
      if (next_read <= now) next_read = now + period;  // late (a pause): no burst to catch up
    }
    polled_.clear();
    polled_.push_back({listener_, POLLIN, 0});
    for (const auto& client : clients_)
      polled_.push_back({client->fd(), short(POLLIN | (client->has_unsent() ? POLLOUT : 0)), 0});
    const auto wait = std::clamp<std::chrono::nanoseconds>(
        next_read - Clock::now(), std::chrono::nanoseconds(0), std::chrono::milliseconds(100));
    const timespec timeout{0, long(wait.count())};
    if (::ppoll(polled_.data(), polled_.size(), &timeout, nullptr) <= 0) continue;  // or EINTR
    serve_clients();  // before accepting: polled_[i + 1] is clients_[i]
    if (polled_[0].revents & POLLIN) accept_clients();
  }
}

void IgtlinkService::read_topics() {
  std::span<const std::byte> needle_message, breathing_message;
  if (const auto needle = needle_.latest();
      needle && (needle.seq() != needle_seen_ || needle.publish_ns() != needle_seen_ns_)) {
    needle_seen_ = needle.seq(), needle_seen_ns_ = needle.publish_ns();
    if (const std::optional<Matrix> matrix = needle_to_reference(*needle)) {
      needle_message = packer_.transform(config_.needle_name, *matrix, needle->header.stamp_ns);
      ++counters_.needle_messages;
    } else {
      ++counters_.not_finite;
    }
  }
  if (!needle_message.empty()) broadcast(Stream::needle, needle_message);
  if (const auto sample = surrogate_.latest();
      sample && (sample.seq() != surrogate_seen_ || sample.publish_ns() != surrogate_seen_ns_)) {
    surrogate_seen_ = sample.seq(), surrogate_seen_ns_ = sample.publish_ns();
    breathing_text(*sample, config_.pause_flow_ml_s, text_);
    breathing_message = packer_.string(config_.breathing_name, text_, sample->header.stamp_ns);
    ++counters_.breathing_messages;
  }
  if (!breathing_message.empty()) broadcast(Stream::breathing, breathing_message);
  report_unreadable(needle_, needle_unreadable_);
  report_unreadable(surrogate_, surrogate_unreadable_);
}

void IgtlinkService::broadcast(Stream stream, std::span<const std::byte> message) {
  latest_[std::size_t(stream)].assign(message.begin(), message.end());
  for (std::size_t i = clients_.size(); i-- > 0;) {
    clients_[i]->queue(stream, message);
    if (!clients_[i]->send_some()) drop(i, clients_[i]->problem());
  }
}

void IgtlinkService::accept_clients() {
  while (true) {
    sockaddr_storage address{};
    socklen_t size = sizeof address;
    const int fd = ::accept4(listener_, reinterpret_cast<sockaddr*>(&address), &size,
                             SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {
      if (errno == EINTR || errno == ECONNABORTED) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK)
        fmt::print(stderr, "tidal-igtlink: accepting a client failed: {}\n", std::strerror(errno));
      return;
    }
    const std::string peer = endpoint_of(reinterpret_cast<const sockaddr*>(&address), size);
    if (clients_.size() >= std::size_t(config_.max_clients)) {
      ::close(fd);
      ++counters_.refused;
      fmt::print(stderr, "tidal-igtlink: {} refused: {} clients are connected (max_clients)\n",
                 peer, clients_.size());
      continue;
    }
    const int on = 1;
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &on, sizeof on);  // a transform is not batched
    ::setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &kSendBufferBytes, sizeof kSendBufferBytes);
    auto client = std::make_unique<Client>(fd, peer);
    for (std::size_t s = 0; s < kStreams; ++s)  // the newest values at once, as a tracker does
      if (!latest_[s].empty()) client->queue(Stream(s), latest_[s]);
    ++counters_.clients;
    clients_.push_back(std::move(client));
    fmt::print(stderr, "tidal-igtlink: {} connected ({} clients)\n", peer, clients_.size());
    if (!clients_.back()->send_some()) drop(clients_.size() - 1, clients_.back()->problem());
  }
}

void IgtlinkService::serve_clients() {
  for (std::size_t i = polled_.size() - 1; i-- > 0;) {
    const short events = polled_[i + 1].revents;
    Client& client = *clients_[i];
    if (events & POLLNVAL) {
      drop(i, "has a socket that is not open");
      continue;
    }
    if (events & (POLLIN | POLLHUP | POLLERR)) {
      const std::uint64_t before = client.incoming().messages();
      if (!client.receive_some()) {
        if (client.sent_garbage()) ++counters_.garbage;
        drop(i, client.problem());
        continue;
      }
      if (before == 0 && client.incoming().messages() > 0)
        fmt::print(stderr,
                   "tidal-igtlink: {} sent a {} message: skipped, as every incoming message is "
                   "(this server only sends)\n",
                   client.peer(), client.incoming().last_type());
    }
    if ((events & POLLOUT) && !client.send_some()) drop(i, client.problem());
  }
}

void IgtlinkService::drop(std::size_t index, const std::string& why) {
  const Client& client = *clients_[index];
  counters_.replaced += client.replaced();
  counters_.skipped += client.incoming().messages();
  fmt::print(stderr, "tidal-igtlink: {} {}: disconnected ({} clients left)\n", client.peer(), why,
             clients_.size() - 1);
  clients_.erase(clients_.begin() + std::ptrdiff_t(index));
}

}  // namespace tidal::services::igtlink
