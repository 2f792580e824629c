#include "program/output.hpp"

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>

namespace tidal::program {
namespace {

struct Stream {
  int fd;
  std::atomic<bool> reader_gone{false};
};
// Trivially destructible: exit() flushes the streams after static destructors have run.
Stream out{STDOUT_FILENO};
Stream err{STDERR_FILENO};

ssize_t write_stream(void* cookie, const char* data, size_t size) {
  auto& stream = *static_cast<Stream*>(cookie);
  size_t done = 0;
  while (done < size && !stream.reader_gone.load(std::memory_order_relaxed)) {
    const ssize_t n = ::write(stream.fd, data + done, size - done);
    if (n >= 0) {
      done += size_t(n);
    } else if (errno == EPIPE) {
      stream.reader_gone.store(true, std::memory_order_relaxed);
    } else if (errno != EINTR) {
      return -1;  // a full disk, a closed descriptor: the caller sees the error
    }
  }
  return ssize_t(size);  // what the gone reader would have read is dropped
}

std::FILE* open_stream(Stream& stream, int buffering) {
  std::FILE* file = ::fopencookie(&stream, "w", {nullptr, write_stream, nullptr, nullptr});
  if (file != nullptr) std::setvbuf(file, nullptr, buffering, buffering == _IONBF ? 0 : BUFSIZ);
  return file;
}

}  // namespace

void survive_lost_readers() {
  std::signal(SIGPIPE, SIG_IGN);
  std::fflush(stdout);
  std::fflush(stderr);
  // glibc lets a program replace its standard streams (they are plain variables), so that
  // every printf and fmt::print in the program, libraries included, goes through the cookie.
  // By line under `tidal launch` too (it sets TIDAL_LINE_BUFFERED), so that its per-process
  // output and log files show each line when it is written.
  const bool by_line = ::isatty(STDOUT_FILENO) || std::getenv("TIDAL_LINE_BUFFERED") != nullptr;
  if (std::FILE* file = open_stream(out, by_line ? _IOLBF : _IOFBF)) stdout = file;
  if (std::FILE* file = open_stream(err, _IONBF)) stderr = file;
}

bool stdout_reader_gone() {
  return out.reader_gone.load(std::memory_order_relaxed);
}

}  // namespace tidal::program
