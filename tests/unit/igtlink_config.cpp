// tidal-igtlink's TOML (services/igtlink/config.cpp): defaults, a full file, and the mistakes
// named by file, line, column and key.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "services/igtlink/config.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::services::igtlink {
namespace {

class IgtlinkConfig_ : public testing::ScratchFolder {
 protected:
  std::filesystem::path write(const std::string& text) {
    std::ofstream(file("igtlink.toml")) << text;
    return file("igtlink.toml");
  }
  std::string error_of(const std::string& text) {
    try {
      load_config(write(text));
    } catch (const ConfigError& error) {
      return error.what();
    }
    ADD_FAILURE() << "no ConfigError for:\n" << text;
    return {};
  }
  std::string at(int line, int column) const {
    return path("igtlink.toml") + ":" + std::to_string(line) + ":" + std::to_string(column) + ": ";
  }
};

TEST_F(IgtlinkConfig_, AnEmptyFileIsSlicersPortOnEveryInterface) {
  const IgtlinkConfig config = load_config(write("# defaults\n"));
  EXPECT_EQ(config.address, "0.0.0.0");
  EXPECT_EQ(config.port, 18944);
  EXPECT_EQ(config.needle_topic, "/haptics/needle");
  EXPECT_EQ(config.surrogate_topic, "/breathing/surrogate");
  EXPECT_EQ(config.rate_hz, 100);
  EXPECT_EQ(config.max_clients, 8);
  EXPECT_EQ(config.needle_name, "NeedleToReference");
  EXPECT_EQ(config.breathing_name, "BreathingState");
  EXPECT_EQ(config.pause_flow_ml_s, 10);
}

TEST_F(IgtlinkConfig_, ReadsEveryKey) {
  const IgtlinkConfig config = load_config(write(R"(address = "127.0.0.1"
port = 18945
needle_topic = "/replay/needle"
surrogate_topic = "/replay/surrogate"
rate_hz = 50
max_clients = 2
needle_name = "StylusToTracker"
breathing_name = "Breathing"
pause_flow_ml_s = 2.5
)"));
  EXPECT_EQ(config.address, "127.0.0.1");
  EXPECT_EQ(config.port, 18945);
  EXPECT_EQ(config.needle_topic, "/replay/needle");
  EXPECT_EQ(config.surrogate_topic, "/replay/surrogate");
  EXPECT_EQ(config.rate_hz, 50);
  EXPECT_EQ(config.max_clients, 2);
  EXPECT_EQ(config.needle_name, "StylusToTracker");
  EXPECT_EQ(config.breathing_name, "Breathing");
  EXPECT_EQ(config.pause_flow_ml_s, 2.5);
}

TEST_F(IgtlinkConfig_, NamesTheLineAndKeyOfEachMistake) {
  EXPECT_TRUE(error_of("prot = 18944\n").starts_with(at(1, 1))) << error_of("prot = 18944\n");
  EXPECT_NE(error_of("prot = 18944\n").find("port"), std::string::npos);  // the keys it knows
  EXPECT_TRUE(error_of("\nport = 70000\n").starts_with(at(2, 8))) << error_of("\nport = 70000\n");
  EXPECT_TRUE(error_of("rate_hz = 0\n").starts_with(at(1, 11)));
  EXPECT_TRUE(error_of("needle_topic = \"haptics\"\n").starts_with(at(1, 16)));
  const std::string long_name = error_of("needle_name = \"NeedleTipToReferenceFrame\"\n");
  EXPECT_TRUE(long_name.starts_with(at(1, 15))) << long_name;
  EXPECT_NE(long_name.find("1 to 20 printable ASCII"), std::string::npos) << long_name;
  EXPECT_TRUE(error_of("breathing_name = \"Needle To\"\n").starts_with(at(1, 18)));
  const std::string same = error_of("needle_name = \"A\"\nbreathing_name = \"A\"\n");
  EXPECT_TRUE(same.starts_with(at(2, 18))) << same;
  EXPECT_NE(error_of("port = 1\n[x]\n").find("x"), std::string::npos);
}

TEST_F(IgtlinkConfig_, NamesAMissingFile) {
  try {
    load_config(file("none.toml"));
    ADD_FAILURE() << "no ConfigError";
  } catch (const ConfigError& error) {
    EXPECT_NE(std::string(error.what()).find("none.toml"), std::string::npos) << error.what();
  }
}

}  // namespace
}  // namespace tidal::services::igtlink
