#include "log/file.hpp"

#include <gtest/gtest.h>

#include <fstream>

#include "log/error.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::log {
namespace {

using LogFile = testing::ScratchFolder;

std::span<const std::byte> text_bytes(std::string_view text) {
  return std::as_bytes(std::span(text.data(), text.size()));
}

// The message of the Error that `call` throws, or "" when it does not throw one.
template <typename Call>
std::string error_of(Call call) {
  try {
    call();
  } catch (const Error& error) {
    return error.what();
  }
  return "";
}

TEST_F(LogFile, WritesEveryByteAndReadsThemBack) {
  OutputFile out(file("a.bin"));
  out.write(text_bytes("hello "), text_bytes("world"));
  out.write(text_bytes("!"));
  EXPECT_EQ(out.position(), 12u);
  out.close();
  InputFile in(file("a.bin"));
  EXPECT_EQ(in.size(), 12u);
  std::vector<std::byte> middle(5);
  in.read_at(6, middle);
  EXPECT_TRUE(std::ranges::equal(middle, text_bytes("world")));
}

TEST_F(LogFile, AFailedWriteIsAnErrorNamingTheFile) {
  // /dev/full takes no byte: every write fails with ENOSPC.
  OutputFile out("/dev/full");
  EXPECT_EQ(error_of([&] { out.write(text_bytes("x")); }),
            "/dev/full: write at byte 0: No space left on device");
}

TEST_F(LogFile, CreatingInAMissingFolderIsAnError) {
  const std::string message = error_of([&] { OutputFile out(file("no/such/folder.mcap")); });
  EXPECT_EQ(message,
            path("no/such/folder.mcap") + ": cannot create the file: No such file or directory");
}

TEST_F(LogFile, ReadingRefusesDirectoriesAndMissingFiles) {
  EXPECT_EQ(error_of([&] { InputFile in(folder_); }),
            folder_.string() + ": is a directory, not an MCAP file");
  EXPECT_EQ(error_of([&] { InputFile in(file("missing.mcap")); }),
            path("missing.mcap") + ": cannot open the file: No such file or directory");
}

TEST_F(LogFile, ReadingPastTheEndIsATruncationError) {
  std::ofstream(file("short.bin")) << "abc";
  InputFile in(file("short.bin"));
  std::vector<std::byte> out(4);
  EXPECT_EQ(error_of([&] { in.read_at(0, out); }),
            path("short.bin") + ": truncated: needs 4 bytes at byte 0, the file ends at byte 3");
  EXPECT_NE(error_of([&] { in.read_at(~std::uint64_t{0}, std::span(out).first(1)); }), "");
}

}  // namespace
}  // namespace tidal::log
