// A file that appears whole or not at all: every Tidal writer (volumes, patient packages,
// pictures, reports) goes through this.
//
//   AtomicFile out("ct.mha");      // writes to a temporary file beside ct.mha
//   out.write(header);
//   out.write(voxels.data(), voxels.size());
//   out.commit();                  // checked to its close and synced, then renamed over ct.mha
//
// Until commit() returns, a file already at the path stays as it was. Every write, the fsync
// and the close are checked (a full disk, a file size limit, an I/O error): a failure throws
// IoError naming the file and removes the temporary. An AtomicFile destroyed without commit()
// (an exception on the way) removes its temporary too. One thread uses an AtomicFile.
#pragma once

#include <cstddef>
#include <filesystem>
#include <string_view>

#include "volume/io_error.hpp"

namespace tidal::volume {

class AtomicFile {
 public:
  // Throws IoError if the path names something other than a regular file (a folder, a
  // device), its folder does not exist, or the temporary cannot be created there. A symbolic
  // link is followed: the file it points to is replaced.
  explicit AtomicFile(std::filesystem::path path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // Appends bytes; throws IoError if they cannot be written.
  void write(const void* bytes, std::size_t size);
  void write(std::string_view text) { write(text.data(), text.size()); }
  // Syncs and closes the temporary and renames it to the path; throws IoError on failure.
  void commit();

  const std::filesystem::path& path() const { return path_; }
  std::size_t bytes_written() const { return written_; }

 private:
  [[noreturn]] void fail(const std::string& what, int error);

  std::filesystem::path path_;    // as given, for messages
  std::filesystem::path target_;  // what is replaced: the path, or the file a link names
  std::filesystem::path temporary_;
  int fd_ = -1;
  std::size_t written_ = 0;
};

// The whole file at once.
void write_file_atomically(const std::filesystem::path& path, std::string_view bytes);

}  // namespace tidal::volume
