#include "log/file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cstring>
#include <string>
#include <vector>

#include "log/error.hpp"

namespace tidal::log {

namespace {

// errno must be read before anything that may change it, so the callers pass it in.
std::string system_error(int error, const std::string& what) {
  return what + ": " + std::strerror(error);
}

}  // namespace

OutputFile::OutputFile(std::filesystem::path path) : path_(std::move(path)) {
  fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw Error(path_, system_error(errno, "cannot create the file"));
}

OutputFile::~OutputFile() {
  if (fd_ >= 0) ::close(fd_);
}

void OutputFile::write(std::span<const std::byte> first, std::span<const std::byte> second) {
  const std::span<const std::byte> parts[2] = {first, second};
  write(parts);
}

void OutputFile::write(std::span<const std::span<const std::byte>> parts) {
  if (fd_ < 0) throw Error(path_, "write after close");
  std::vector<iovec> vectors;
  vectors.reserve(parts.size());
  for (const std::span<const std::byte> part : parts)
    if (!part.empty()) vectors.push_back({const_cast<std::byte*>(part.data()), part.size()});
  iovec* part = vectors.data();
  std::size_t count = vectors.size();
  while (count > 0) {
    const ssize_t written =
        ::writev(fd_, part, static_cast<int>(std::min<std::size_t>(count, IOV_MAX)));
    if (written < 0 && errno == EINTR) continue;
    if (written < 0) {
      const int error = errno;
      throw Error(path_, system_error(error, "write at byte " + std::to_string(position_)));
    }
    if (written == 0)
      throw Error(path_,
                  "write at byte " + std::to_string(position_) + ": the system took no bytes");
    position_ += static_cast<std::uint64_t>(written);
    auto left = static_cast<std::size_t>(written);
    while (count > 0 && left >= part->iov_len) {
      left -= part->iov_len;
      ++part;
      --count;
    }
    if (count > 0) {
      part->iov_base = static_cast<std::byte*>(part->iov_base) + left;
      part->iov_len -= left;
    }
  }
}

void OutputFile::sync() {
  if (fd_ < 0) throw Error(path_, "sync after close");
  if (::fdatasync(fd_) != 0) throw Error(path_, system_error(errno, "fdatasync"));
}

void OutputFile::close() {
  if (fd_ < 0) return;
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0) throw Error(path_, system_error(errno, "close"));
}

InputFile::InputFile(std::filesystem::path path) : path_(std::move(path)) {
  fd_ = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw Error(path_, system_error(errno, "cannot open the file"));
  struct stat info {};
  if (::fstat(fd_, &info) != 0) {
    const std::string fault = system_error(errno, "fstat");
    ::close(fd_);
    throw Error(path_, fault);
  }
  if (!S_ISREG(info.st_mode)) {
    ::close(fd_);
    throw Error(path_, S_ISDIR(info.st_mode) ? "is a directory, not an MCAP file"
                                             : "is not a regular file, not an MCAP file");
  }
  size_ = static_cast<std::uint64_t>(info.st_size);
}

InputFile::~InputFile() {
  if (fd_ >= 0) ::close(fd_);
}

void InputFile::read_at(std::uint64_t offset, std::span<std::byte> out) const {
  if (offset > size_ || out.size() > size_ - offset)
    throw Error(path_, "truncated: needs " + std::to_string(out.size()) + " bytes at byte " +
                           std::to_string(offset) + ", the file ends at byte " +
                           std::to_string(size_));
  std::size_t done = 0;
  while (done < out.size()) {
    const ssize_t got =
        ::pread(fd_, out.data() + done, out.size() - done, static_cast<off_t>(offset + done));
    if (got < 0 && errno == EINTR) continue;
    if (got < 0) {
      const int error = errno;
      throw Error(path_, system_error(error, "read at byte " + std::to_string(offset + done)));
    }
    if (got == 0)
      throw Error(path_, "truncated: the file ends at byte " + std::to_string(offset + done) +
                             " while being read (it shrank)");
    done += static_cast<std::size_t>(got);
  }
}

}  // namespace tidal::log
