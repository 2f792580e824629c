// A file appears whole or not at all: a failed write (a file size limit, as a full disk would
// fail it) is an IoError naming the file, the file that was there stays, no temporary is left.
#include "volume/atomic_file.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "support/limits.hpp"
#include "support/volumes.hpp"

namespace tidal::volume {
namespace {

namespace fs = std::filesystem;
using testing::read_bytes;
using testing::write_bytes;

class AtomicFileTest : public testing::ScratchFolder {
 protected:
  int files_in_folder() const {
    return int(std::distance(fs::directory_iterator(folder_), fs::directory_iterator()));
  }
};

TEST_F(AtomicFileTest, ReplacesTheFileOnlyAtCommit) {
  write_bytes(file("out.txt"), "old");
  AtomicFile out(file("out.txt"));
  out.write("new ");
  out.write("text");
  EXPECT_EQ(read_bytes(file("out.txt")), "old");
  EXPECT_EQ(files_in_folder(), 2);  // the temporary beside it
  out.commit();
  EXPECT_EQ(read_bytes(file("out.txt")), "new text");
  EXPECT_EQ(out.bytes_written(), 8u);
  EXPECT_EQ(files_in_folder(), 1);
}

TEST_F(AtomicFileTest, LeavesNothingWhenAbandoned) {
  write_bytes(file("out.txt"), "old");
  {
    AtomicFile out(file("out.txt"));
    out.write("half of it");
  }
  EXPECT_EQ(read_bytes(file("out.txt")), "old");
  EXPECT_EQ(files_in_folder(), 1);
}

TEST_F(AtomicFileTest, AFailedWriteIsAnErrorAndKeepsTheOldFile) {
  write_bytes(file("out.txt"), "old");
  const std::string text(5000, 'x');
  const int exit_code = testing::in_limited_child({.file_size_bytes = 1000}, [&] {
    try {
      write_file_atomically(file("out.txt"), text);
      return 2;  // a write past the limit taken for success
    } catch (const IoError& e) {
      const std::string message = e.what();
      return message.find(path("out.txt")) != std::string::npos &&
                     message.find("File too large") != std::string::npos
                 ? 0
                 : 3;
    }
  });
  EXPECT_EQ(exit_code, 0);
  EXPECT_EQ(read_bytes(file("out.txt")), "old");
  EXPECT_EQ(files_in_folder(), 1);
}

TEST_F(AtomicFileTest, RefusesAMissingFolderAndWhatIsNotARegularFile) {
  EXPECT_IO_ERROR(AtomicFile{file("absent/out.txt")}, file("absent/out.txt"), "does not exist");
  fs::create_directory(file("folder"));
  EXPECT_IO_ERROR(write_file_atomically(file("folder"), "text"), file("folder"),
                  "it exists and is not a regular file");
  // As root, renaming over /dev/null would replace the device with a file.
  EXPECT_IO_ERROR(AtomicFile{"/dev/null"}, "/dev/null", "it exists and is not a regular file");
  EXPECT_EQ(files_in_folder(), 1);
  EXPECT_TRUE(fs::is_character_file("/dev/null"));
}

TEST_F(AtomicFileTest, ReplacesTheFileALinkPointsTo) {
  write_bytes(file("real.txt"), "old");
  fs::create_symlink("real.txt", file("link.txt"));
  write_file_atomically(file("link.txt"), "new");
  EXPECT_TRUE(fs::is_symlink(file("link.txt")));
  EXPECT_EQ(read_bytes(file("real.txt")), "new");
  EXPECT_EQ(files_in_folder(), 2);
}

}  // namespace
}  // namespace tidal::volume
