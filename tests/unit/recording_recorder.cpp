#include "recording/recorder.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

namespace tidal::recording {
namespace {

TEST(SplitFile, NumbersTheFilesBeforeTheEnding) {
  EXPECT_EQ(split_file("/logs/run.mcap", 0), std::filesystem::path("/logs/run_0.mcap"));
  EXPECT_EQ(split_file("run.mcap", 12), std::filesystem::path("run_12.mcap"));
}

TEST(MatchesAny, TakesNamesAndGlobsWhoseStarCrossesSlashes) {
  EXPECT_TRUE(matches_any({"/breathing/surrogate"}, "/breathing/surrogate"));
  EXPECT_FALSE(matches_any({"/breathing/surrogate"}, "/breathing/surrogate2"));
  EXPECT_TRUE(matches_any({"/model/*"}, "/model/field"));
  EXPECT_TRUE(matches_any({"/*"}, "/haptics/device/state"));
  EXPECT_TRUE(matches_any({"/a", "/haptics/?eedle"}, "/haptics/needle"));
  EXPECT_FALSE(matches_any({}, "/a"));
}

TEST(FieldModeName, SaysTheModeAsTheFlagDoes) {
  EXPECT_EQ(field_mode_name(FieldMode::Digest, 1), "digest");
  EXPECT_EQ(field_mode_name(FieldMode::Every, 10), "every 10");
  EXPECT_EQ(field_mode_name(FieldMode::All, 1), "all");
}

class RecorderRefuses : public ::testing::Test {
 protected:
  std::filesystem::path file_ = std::filesystem::temp_directory_path() /
                                ("tidal-recorder-" + std::to_string(::getpid()) + ".mcap");
  void TearDown() override { std::filesystem::remove(file_); }
};

TEST_F(RecorderRefuses, NoTopics) {
  EXPECT_THROW(Recorder({.file = file_}), RecorderError);
  EXPECT_FALSE(std::filesystem::exists(file_));
}

TEST_F(RecorderRefuses, ANameThatIsNoTopic) {
  EXPECT_THROW(Recorder({.file = file_, .topics = {"no/slash"}}), RecorderError);
}

TEST_F(RecorderRefuses, AnExistingFileWhichItKeeps) {
  std::ofstream(file_) << "keep me";
  EXPECT_THROW(Recorder({.file = file_, .topics = {"/a"}}), RecorderError);
  std::ifstream in(file_);
  std::string text;
  std::getline(in, text);
  EXPECT_EQ(text, "keep me");
}

}  // namespace
}  // namespace tidal::recording
