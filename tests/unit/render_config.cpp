// tidal-render's look file (services/render/config.hpp): label colours and opacities over the
// default table, and errors that name the file, line, table and key.
#include "services/render/config.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>

namespace tidal::services::render {
namespace {

class LookFile : public ::testing::Test {
 protected:
  void TearDown() override { std::filesystem::remove(path_); }
  TransferFunction read(const std::string& text) {
    std::ofstream(path_) << text;
    return read_look(path_, default_transfer());
  }
  // The error's message for a file of `text`, "" if it reads.
  std::string error_of(const std::string& text) {
    try {
      read(text);
    } catch (const config::ConfigError& error) {
      return error.what();
    }
    return "";
  }
  const std::filesystem::path path_ = std::filesystem::temp_directory_path() /
                                      ("render-look-" + std::to_string(::getpid()) + ".toml");
};

TEST_F(LookFile, SetsTheLabelsItNamesAndKeepsTheRestOfTheTable) {
  const TransferFunction look = read(
      "[label.liver]\ncolour = [0.1, 0.9, 0.2]\nopacity_mm = 0.5\n"
      "[label.body]\nopacity_mm = 0\n");
  const TransferFunction defaults = default_transfer();
  const LabelStyle liver = look.at(*label_named("liver"));
  EXPECT_EQ(liver.colour, glm::vec3(0.1f, 0.9f, 0.2f));
  EXPECT_EQ(liver.opacity_mm, 0.5f);
  const LabelStyle body = look.at(*label_named("body"));
  EXPECT_EQ(body.opacity_mm, 0.0f);
  EXPECT_EQ(body.colour, defaults.at(*label_named("body")).colour);  // left out: kept
  EXPECT_EQ(look.at(*label_named("spine")).opacity_mm,
            defaults.at(*label_named("spine")).opacity_mm);
  EXPECT_EQ(look.window.level_hu, defaults.window.level_hu);
  EXPECT_EQ(read("").at(*label_named("liver")).opacity_mm,
            defaults.at(*label_named("liver")).opacity_mm);  // an empty file changes nothing
}

TEST_F(LookFile, NamesTheFileLineTableAndKeyOfWhatIsWrong) {
  const std::string file = path_.string();
  const std::string unknown = error_of("[label.livre]\nopacity_mm = 0.1\n");
  EXPECT_TRUE(unknown.starts_with(file + ":1:")) << unknown;
  EXPECT_NE(unknown.find("[label] key \"livre\" is unknown"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("liver"), std::string::npos) << unknown;  // the names it knows
  const std::string colour = error_of("\n[label.liver]\ncolour = [0.1, 2, 0.2]\n");
  EXPECT_TRUE(colour.starts_with(file + ":3:")) << colour;
  EXPECT_NE(colour.find("[label.liver] key \"colour\" must be 3 numbers 0 … 1"), std::string::npos)
      << colour;
  const std::string opacity = error_of("[label.liver]\nopacity_mm = -1\n");
  EXPECT_NE(opacity.find("[label.liver] key \"opacity_mm\" is -1: give 0 … 1"), std::string::npos)
      << opacity;
  const std::string key = error_of("[label.liver]\ncolor = [1, 0, 0]\n");
  EXPECT_NE(key.find("[label.liver] key \"color\" is unknown (known: colour, opacity_mm)"),
            std::string::npos)
      << key;
  const std::string top = error_of("[window]\nlevel_hu = 40\n");
  EXPECT_NE(top.find("key \"window\" is unknown (known: label)"), std::string::npos) << top;
  std::filesystem::remove(path_);
  const std::string missing = [&] {
    try {
      read_look(path_, default_transfer());
    } catch (const config::ConfigError& error) {
      return std::string(error.what());
    }
    return std::string();
  }();
  EXPECT_TRUE(missing.starts_with(file + ": no such file")) << missing;
}

}  // namespace
}  // namespace tidal::services::render
