#include "volume/atomic_file.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <random>
#include <utility>

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;

const std::string kNothingReplaced =
    "Check that the disk is not full and that no file size limit (ulimit -f) stops it; "
    "nothing was replaced";

// A fresh name beside `path`; O_EXCL makes two writers of one path use two temporaries.
int create_temporary(const fs::path& path, fs::path& temporary) {
  std::random_device entropy;
  for (int attempt = 0; attempt < 100; ++attempt) {
    temporary = path;
    temporary += fmt::format(".partial-{:08x}", entropy());
    // 0666 as std::ofstream would create it; the umask applies.
    const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0 || errno != EEXIST) return fd;
  }
  errno = EEXIST;
  return -1;
}

// The rename is on disk only once its folder is synced; some file systems cannot, which
// changes nothing about the file itself.
void sync_folder(const fs::path& folder) {
  const int fd = ::open(folder.empty() ? "." : folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

AtomicFile::AtomicFile(fs::path path) : path_(std::move(path)), target_(path_) {
  std::error_code error;
  // A link is followed, so that the file it points to is replaced, not the link.
  if (fs::is_symlink(path_, error)) target_ = fs::weakly_canonical(path_, error);
  const fs::file_status status = fs::status(target_, error);
  if (fs::exists(status) && !fs::is_regular_file(status))  // a folder, /dev/null, a FIFO
    throw IoError(path_, "it exists and is not a regular file, so it cannot be replaced",
                  "Give the name of a file");
  const fs::path folder = target_.parent_path();
  if (!folder.empty() && !fs::is_directory(folder))
    throw IoError(path_, fmt::format("folder {} does not exist", folder.string()),
                  "Create it first");
  fd_ = create_temporary(target_, temporary_);
  if (fd_ < 0)
    throw IoError(path_, fmt::format("cannot create a file beside it ({})", std::strerror(errno)),
                  "Check that the folder is writable");
}

AtomicFile::~AtomicFile() {
  if (fd_ < 0) return;
  ::close(fd_);
  ::unlink(temporary_.c_str());
}

void AtomicFile::fail(const std::string& what, int error) {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  ::unlink(temporary_.c_str());
  throw IoError(path_, fmt::format("{} ({})", what, std::strerror(error)), kNothingReplaced);
}

void AtomicFile::write(const void* bytes, std::size_t size) {
  if (fd_ < 0) throw IoError(path_, "it was already committed or failed", "Write it again");
  const auto* at = static_cast<const char*>(bytes);
  while (size > 0) {
    const ssize_t done = ::write(fd_, at, size);
    if (done < 0 && errno == EINTR) continue;
    // A full disk can also show as a write of 0 bytes.
    if (done <= 0)
      fail(fmt::format("cannot write it after {} bytes", written_), done < 0 ? errno : ENOSPC);
    at += done;
    size -= static_cast<std::size_t>(done);
    written_ += static_cast<std::size_t>(done);
  }
}

void AtomicFile::commit() {
  if (fd_ < 0) throw IoError(path_, "it was already committed or failed", "Write it again");
  // Delayed allocation can report a full disk only here, at the sync or the close.
  if (::fsync(fd_) != 0) fail(fmt::format("cannot write its {} bytes to disk", written_), errno);
  const int fd = std::exchange(fd_, -1);
  if (::close(fd) != 0) {
    const int error = errno;
    ::unlink(temporary_.c_str());
    throw IoError(path_, fmt::format("cannot close it ({})", std::strerror(error)),
                  kNothingReplaced);
  }
  if (::rename(temporary_.c_str(), target_.c_str()) != 0) {
    const int error = errno;
    ::unlink(temporary_.c_str());
    throw IoError(path_, fmt::format("cannot replace it ({})", std::strerror(error)),
                  "Check the folder's permissions");
  }
  sync_folder(target_.parent_path());
}

void write_file_atomically(const fs::path& path, std::string_view bytes) {
  AtomicFile file(path);
  file.write(bytes);
  file.commit();
}

}  // namespace tidal::volume
