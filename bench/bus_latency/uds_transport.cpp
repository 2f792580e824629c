// `uds`: a Unix domain stream socket pair. Every byte of every message is copied through the
// kernel (that is the point of the comparison). Event mode: blocking read(); poll mode:
// non-blocking read() in a loop.
#include <fcntl.h>
#include <fmt/format.h>
#include <sys/socket.h>
#include <unistd.h>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

#include "transports.hpp"

namespace tidal::bench {
namespace {

// The kernel caps this at net.core.wmem_max; bigger buffers mean fewer wake-ups per large
// message.
constexpr int kSocketBuffer = 4 << 20;

// A page-aligned buffer, written whole once so that no page fault lands in a measurement.
class Buffer {
 public:
  explicit Buffer(std::size_t bytes) : bytes_(bytes) {
    data_ = static_cast<std::byte*>(std::aligned_alloc(4096, (bytes + 4095) / 4096 * 4096));
    if (data_ == nullptr) throw std::runtime_error(fmt::format("cannot allocate {} bytes", bytes));
    std::memset(data_, 0x5a, bytes);
  }
  ~Buffer() { std::free(data_); }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  std::byte* data() const { return data_; }
  std::size_t size() const { return bytes_; }

 private:
  std::byte* data_;
  std::size_t bytes_;
};

class UdsSender final : public Sender {
 public:
  UdsSender(int fd, std::size_t bytes) : fd_(fd), buffer_(bytes) {
    ::setsockopt(fd_, SOL_SOCKET, SO_SNDBUF, &kSocketBuffer, sizeof kSocketBuffer);
  }
  ~UdsSender() override { ::close(fd_); }

  bool wait_for_reader(Control& /*control*/) override { return true; }

  bool send(std::uint64_t seq, bool /*fill*/, Control& control) override {
    // The buffer was written whole when it was made; the socket copies all of it anyway.
    write_tail(buffer_.data(), buffer_.size(), seq);
    write_head(buffer_.data(), seq);
    std::size_t sent = 0;
    while (sent < buffer_.size()) {
      const ssize_t n = ::write(fd_, buffer_.data() + sent, buffer_.size() - sent);
      if (n > 0) {
        sent += static_cast<std::size_t>(n);
      } else if (n < 0 && errno != EINTR) {
        control.fail(fmt::format("uds publisher: write: {}", std::strerror(errno)));
        return false;
      }
    }
    return true;
  }

 private:
  int fd_;
  Buffer buffer_;
};

class UdsReceiver final : public Receiver {
 public:
  UdsReceiver(int fd, std::size_t bytes, Mode mode) : fd_(fd), mode_(mode), buffer_(bytes) {
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &kSocketBuffer, sizeof kSocketBuffer);
    if (mode_ == Mode::Poll) {
      ::fcntl(fd_, F_SETFL, ::fcntl(fd_, F_GETFL) | O_NONBLOCK);
    } else {  // a blocking read gives up after this long (EAGAIN)
      const timeval limit{kReceiveTimeout.count(), 0};
      ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &limit, sizeof limit);
    }
  }
  ~UdsReceiver() override { ::close(fd_); }

  bool receive(Received& out, Control& control) override {
    std::size_t got = 0;
    Spin spin(control, kReceiveTimeout);
    while (got < buffer_.size()) {
      const ssize_t n = ::read(fd_, buffer_.data() + got, buffer_.size() - got);
      if (n > 0) {
        got += static_cast<std::size_t>(n);
      } else if (n == 0) {
        control.fail("uds reader: the publisher closed the socket early");
        return false;
      } else if (errno == EAGAIN && mode_ == Mode::Poll) {
        if (!spin.again()) return timed_out(control, spin);
      } else if (errno == EAGAIN) {
        control.fail("uds reader: no message within the timeout");
        return false;
      } else if (errno != EINTR) {
        control.fail(fmt::format("uds reader: read: {}", std::strerror(errno)));
        return false;
      }
    }
    read_payload(buffer_.data(), buffer_.size(), out);
    return true;
  }

 private:
  static bool timed_out(Control& control, const Spin& spin) {
    if (spin.expired()) control.fail("uds reader: no message within the timeout");
    return false;
  }

  int fd_;
  Mode mode_;
  Buffer buffer_;
};

class UdsTransport final : public Transport {
 public:
  std::string_view name() const override { return "uds"; }
  std::uint64_t warmup(std::size_t /*payload_bytes*/) const override { return 3; }

  void prepare(const Run& /*run*/) override {
    int fds[2];
    if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fds) != 0)
      throw std::runtime_error(fmt::format("socketpair: {}", std::strerror(errno)));
    publisher_fd_ = fds[0];
    reader_fd_ = fds[1];
  }
  // The benchmark process keeps neither end: a reader must see EOF when the publisher ends.
  void forked(const Run& /*run*/) override { close_both(); }

  std::unique_ptr<Sender> open_sender(const Run& run) override {
    ::close(reader_fd_);
    return std::make_unique<UdsSender>(publisher_fd_, run.payload_bytes);
  }
  std::unique_ptr<Receiver> open_receiver(const Run& run) override {
    ::close(publisher_fd_);
    return std::make_unique<UdsReceiver>(reader_fd_, run.payload_bytes, run.mode);
  }

  ~UdsTransport() override { close_both(); }

 private:
  void close_both() {
    if (publisher_fd_ >= 0) ::close(publisher_fd_);
    if (reader_fd_ >= 0) ::close(reader_fd_);
    publisher_fd_ = reader_fd_ = -1;
  }
  int publisher_fd_ = -1;
  int reader_fd_ = -1;
};

}  // namespace

std::unique_ptr<Transport> make_uds_transport() {
  return std::make_unique<UdsTransport>();
}

}  // namespace tidal::bench
