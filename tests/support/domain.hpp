// A private TIDAL_DOMAIN per test, so tests run in parallel without seeing each other, and a
// check that the test left no segment behind.
#pragma once

#include <gtest/gtest.h>

#include <fmt/format.h>
#include <unistd.h>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

namespace tidal::testing {

inline std::vector<std::string> files_of_domain(const std::string& domain) {
  std::vector<std::string> names;
  std::error_code error;
  for (const auto& file : std::filesystem::directory_iterator("/dev/shm", error)) {
    std::string name = file.path().filename().string();
    if (name.starts_with(fmt::format("tidal.{}.", domain))) names.push_back(name);
  }
  return names;
}

class PrivateDomain : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    // t<pid>-<n>-<test name>, cut to 32 characters of [A-Za-z0-9-].
    domain_ = fmt::format("t{}-{}-{}", ::getpid(), counter()++, info->name()).substr(0, 32);
    for (char& c : domain_)
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-') c = '-';
    ::setenv("TIDAL_DOMAIN", domain_.c_str(), 1);
  }
  void TearDown() override {
    EXPECT_TRUE(files_of_domain(domain_).empty()) << "segments left in /dev/shm";
    for (const auto& name : files_of_domain(domain_))
      std::filesystem::remove(std::filesystem::path("/dev/shm") / name);
    ::unsetenv("TIDAL_DOMAIN");
  }
  static int& counter() {
    static int value = 0;
    return value;
  }
  std::string domain_;
};

}  // namespace tidal::testing
