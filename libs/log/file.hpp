// Checked file I/O for logs: a failed or short read or write is an Error naming the file and
// what the system said, never a silent loss.
//
//   log::OutputFile out("run.mcap");        // created, or truncated
//   out.write(bytes);                        // all of them, or an Error
//   out.close();                             // close(2)'s answer is checked too
//
// A file object belongs to one thread. Every function but position() and size() may throw
// Error; destructors never throw.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>

namespace tidal::log {

class OutputFile {
 public:
  // Creates `path` (or truncates it), mode 0644 less the umask.
  explicit OutputFile(std::filesystem::path path);
  ~OutputFile();  // closes, ignoring errors: call close() to see them
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;

  // Writes every byte of `first` then `second` (one system call where the kernel takes them).
  void write(std::span<const std::byte> first, std::span<const std::byte> second = {});
  // Writes every byte of every part, in order, gathered (writev), copying none of them.
  void write(std::span<const std::span<const std::byte>> parts);
  // Flushes the file to the storage device (fdatasync).
  void sync();
  void close();
  // Bytes written so far.
  std::uint64_t position() const { return position_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
  std::uint64_t position_ = 0;
};

class InputFile {
 public:
  // Opens `path` for reading; refuses what is not a regular file (a directory, a device).
  explicit InputFile(std::filesystem::path path);
  ~InputFile();
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;

  // The size when opened: a file that grows later is read up to it.
  std::uint64_t size() const { return size_; }
  // Fills `out` with the bytes at `offset`; an Error when the file has fewer.
  void read_at(std::uint64_t offset, std::span<std::byte> out) const;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
  std::uint64_t size_ = 0;
};

}  // namespace tidal::log
