// A fresh folder per test, for the files a test writes.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace tidal::testing {

// A fresh folder under the system's temporary folder, removed with the fixture
// (kept when the test failed, to look at).
class ScratchFolder : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    folder_ = std::filesystem::temp_directory_path() /
              (std::string("tidal-") + info->test_suite_name() + "-" + info->name() + "-" +
               std::to_string(::getpid()));
    std::filesystem::remove_all(folder_);
    std::filesystem::create_directories(folder_);
  }
  void TearDown() override {
    if (!HasFailure()) std::filesystem::remove_all(folder_);
  }
  std::filesystem::path file(const std::string& name) const { return folder_ / name; }
  std::string path(const std::string& name) const { return file(name).string(); }

  std::filesystem::path folder_;
};

}  // namespace tidal::testing
