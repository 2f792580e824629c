// tidal-bridge's TOML (services/bridge/config.cpp): a full file read back, the QoS each type
// gets, every kind of mistake named by file, line, column and key, and the Cyclone DDS
// configuration the [dds] keys turn into.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "services/bridge/config.hpp"
#include "support/scratch_folder.hpp"

namespace tidal::services::bridge {
namespace {

class BridgeConfig_ : public testing::ScratchFolder {
 protected:
  std::filesystem::path write(const std::string& text, const std::string& name = "bridge.toml") {
    std::ofstream(file(name)) << text;
    return file(name);
  }
  std::string error_of(const std::string& text) {
    const std::filesystem::path path = write(text);
    try {
      load_config(path);
    } catch (const ConfigError& error) {
      return error.what();
    }
    ADD_FAILURE() << "no ConfigError for:\n" << text;
    return {};
  }
  std::string at(int line, int column) const {
    return path("bridge.toml") + ":" + std::to_string(line) + ":" + std::to_string(column) + ": ";
  }
};

TEST_F(BridgeConfig_, ReadsEveryKey) {
  write("<CycloneDDS/>", "more.xml");
  const BridgeConfig config = load_config(write(R"(
[dds]
domain_id = 7
peers = ["10.0.0.2", "host-b.lab"]
interface = "veth-a"
cyclone_config = "more.xml"

[[out]]
topic = "/breathing/surrogate"
type = "SurrogateSample"

[[out]]
topic = "/haptics/needle"
type = "tidal_msgs/msg/NeedleState"
qos = "reliable"
depth = 20

[[in]]
topic = "/robot/device"
type = "DeviceState"
)"));
  EXPECT_EQ(config.dds.domain_id, 7u);
  EXPECT_EQ(config.dds.peers, (std::vector<std::string>{"10.0.0.2", "host-b.lab"}));
  EXPECT_EQ(config.dds.network_interface, "veth-a");
  EXPECT_EQ(config.dds.cyclone_config, std::filesystem::absolute(file("more.xml")));
  ASSERT_EQ(config.topics.size(), 3u);
  EXPECT_EQ(config.topics[0].topic, "/breathing/surrogate");
  EXPECT_EQ(config.topics[0].type->name, "SurrogateSample");
  EXPECT_EQ(config.topics[0].direction, Direction::Out);
  EXPECT_EQ(config.topics[0].delivery, Delivery::Reliable);
  EXPECT_EQ(config.topics[0].depth, 50);
  EXPECT_EQ(config.topics[1].type->name, "NeedleState");
  EXPECT_EQ(config.topics[1].delivery, Delivery::Reliable);
  EXPECT_EQ(config.topics[1].depth, 20);
  EXPECT_EQ(config.topics[2].direction, Direction::In);
  EXPECT_EQ(config.topics[2].delivery, Delivery::Stream);
  EXPECT_EQ(config.topics[2].depth, 5);
}

TEST_F(BridgeConfig_, GivesLatchedTopicsTransientLocalDepthOne) {
  const BridgeConfig config = load_config(write(R"(
[[out]]
topic = "/model/info"
type = "ModelInfo"
[[out]]
topic = "/station/status"
type = "ProcessStatus"
)"));
  for (const BridgedTopic& topic : config.topics) {
    EXPECT_EQ(topic.delivery, Delivery::Latched) << topic.topic;
    EXPECT_EQ(topic.depth, 1) << topic.topic;
  }
  EXPECT_EQ(config.dds.domain_id, 0u);
  EXPECT_TRUE(config.dds.peers.empty());
}

TEST_F(BridgeConfig_, RefusesMotionFieldAndSaysToBridgeTheSurrogate) {
  const std::string error = error_of("[[out]]\ntopic = \"/model/field\"\ntype = \"MotionField\"\n");
  EXPECT_TRUE(error.starts_with(at(3, 8) + "[[out]] key \"type\" is MotionField, which is never "
                                           "bridged"))
      << error;
  EXPECT_NE(error.find("bridge /breathing/surrogate (SurrogateSample) and run tidal-model on each "
                       "host"),
            std::string::npos)
      << error;
}

TEST_F(BridgeConfig_, RefusesATopicBridgedBothWays) {
  const std::string error = error_of(R"([[out]]
topic = "/breathing/surrogate"
type = "SurrogateSample"
[[in]]
topic = "/breathing/surrogate"
type = "SurrogateSample"
)");
  EXPECT_EQ(error, at(5, 9) + "[[in]] key \"topic\" is \"/breathing/surrogate\", which " +
                       path("bridge.toml") +
                       ":1:1 ([[out]]) bridges already: a topic goes one way, and bridging it "
                       "both ways would loop");
}

TEST_F(BridgeConfig_, NamesFileLineAndKeyOfEveryMistake) {
  EXPECT_TRUE(error_of("[[out]]\ntopic = \"/a\"\ntype = \"Nope\"\n")
                  .starts_with(at(3, 8) + "[[out]] key \"type\" is \"Nope\", which is no message "
                                          "type: give one of Clock, DeviceState, "));
  EXPECT_EQ(
      error_of("[[out]]\ntype = \"ModelInfo\"\n"),
      at(1, 1) + "[[out]] key \"topic\" is missing: add e.g. topic = \"/breathing/surrogate\"");
  EXPECT_TRUE(error_of("[[in]]\ntopic = \"no slash\"\ntype = \"Clock\"\n")
                  .starts_with(at(2, 9) + "[[in]] key \"topic\" is \"no slash\": "));
  EXPECT_EQ(error_of("[[out]]\ntopic = \"/a\"\ntype = \"Clock\"\nqos = \"fast\"\n"),
            at(4, 7) + "[[out]] key \"qos\" is \"fast\": give one of stream, reliable, latched");
  EXPECT_EQ(error_of("[[out]]\ntopic = \"/a\"\ntype = \"Clock\"\ndepth = 0\n"),
            at(4, 9) + "[[out]] key \"depth\" is 0: give 1 … 10000");
  EXPECT_EQ(error_of("[[out]]\ntopic = \"/a\"\ntype = \"Clock\"\nrate = 3\n"),
            at(4, 1) + "[[out]] key \"rate\" is unknown (known: topic, type, qos, depth)");
  EXPECT_EQ(error_of("[dds]\ndomain_id = 300\n[[out]]\ntopic = \"/a\"\ntype = \"Clock\"\n"),
            at(2, 13) + "[dds] key \"domain_id\" is 300: give 0 … 232");
  EXPECT_EQ(error_of("[dds]\npeers = \"10.0.0.2\"\n[[out]]\ntopic = \"/a\"\ntype = \"Clock\"\n"),
            at(2, 9) +
                "[dds] key \"peers\" must be an array of non-empty strings, e.g. peers = "
                "[\"192.168.10.2\"]");
  EXPECT_EQ(error_of("[dds]\ninterface = \"a<b\"\n[[out]]\ntopic = \"/a\"\ntype = \"Clock\"\n"),
            at(2, 13) + "[dds] key \"interface\" holds \"a<b\": give a plain address or name");
  EXPECT_TRUE(error_of("[dds]\ncyclone_config = \"gone.xml\"\n[[out]]\ntopic = \"/a\"\ntype = "
                       "\"Clock\"\n")
                  .starts_with(at(2, 18) + "[dds] key \"cyclone_config\" names "));
  EXPECT_EQ(error_of("out = 3\n"),
            at(1, 7) + "key \"out\" must be tables written [[out]], one per topic");
  EXPECT_TRUE(error_of("[dds]\ndomain_id = 1\n")
                  .starts_with(path("bridge.toml") + ": bridges no topic: add [[out]]"));
}

TEST(CycloneConfiguration, TurnsPeersIntoUnicastDiscoveryAfterTheEnvironment) {
  DdsSettings dds;
  EXPECT_EQ(cyclone_configuration(dds, ""), "");
  EXPECT_EQ(cyclone_configuration(dds, "file:///etc/dds.xml"), "file:///etc/dds.xml");
  dds.peers = {"10.0.0.2", "10.0.0.3"};
  dds.network_interface = "veth-a";
  dds.cyclone_config = "/etc/tidal/loss.xml";
  EXPECT_EQ(cyclone_configuration(dds, "file:///etc/dds.xml"),
            "file:///etc/dds.xml,<CycloneDDS><Domain Id=\"any\"><General><Interfaces>"
            "<NetworkInterface name=\"veth-a\"/></Interfaces><AllowMulticast>false</"
            "AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex><Peers>"
            "<Peer address=\"10.0.0.2\"/><Peer address=\"10.0.0.3\"/></Peers></Discovery></"
            "Domain></CycloneDDS>,file:///etc/tidal/loss.xml");
}

}  // namespace
}  // namespace tidal::services::bridge
