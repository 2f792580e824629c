#include "services/bridge/config.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <map>
#include <string_view>

#include "bus/names.hpp"

namespace tidal::services::bridge {

namespace {

using config::Section;

constexpr std::string_view kExampleTopic =
    "[[out]]\ntopic = \"/breathing/surrogate\"\ntype = \"SurrogateSample\"";

std::string message_types() {
  std::vector<std::string_view> names;
  for (const msg::Descriptor* type : msg::all_descriptors()) names.push_back(type->name);
  return fmt::format("{}", fmt::join(names, ", "));
}

// A value that goes into Cyclone's XML as it is: an address, a host or an interface name.
void check_plain(const Section& section, std::string_view key, const std::string& value) {
  if (value.find_first_of("<>&\"' \t\n,") != std::string::npos)
    section.fail(key, fmt::format("holds \"{}\": give a plain address or name", value));
}

DdsSettings parse_dds(const std::filesystem::path& file, const Section& dds) {
  DdsSettings settings;
  settings.domain_id = std::uint32_t(dds.integer("domain_id", 0, 0, 232));
  settings.peers = dds.texts("peers", "[\"192.168.10.2\"]");
  for (const std::string& peer : settings.peers) check_plain(dds, "peers", peer);
  settings.network_interface = dds.text("interface", "");
  check_plain(dds, "interface", settings.network_interface);
  if (dds.has("cyclone_config")) {
    settings.cyclone_config =
        file.parent_path() / dds.name("cyclone_config", "", "\"cyclonedds.xml\"");
    std::error_code error;
    if (!std::filesystem::is_regular_file(settings.cyclone_config, error))
      dds.fail("cyclone_config",
               fmt::format("names {}, which is not a file: give a Cyclone DDS XML file "
                           "(relative to the folder of {})",
                           settings.cyclone_config.string(), file.string()));
    settings.cyclone_config = std::filesystem::absolute(settings.cyclone_config);
  }
  return settings;
}

BridgedTopic parse_topic(const Section& entry, Direction direction) {
  BridgedTopic topic;
  topic.direction = direction;
  topic.topic = entry.required_text("topic", "\"/breathing/surrogate\"");
  if (const std::string problem = bus::topic_error(topic.topic); !problem.empty())
    entry.fail("topic", fmt::format("is \"{}\": {}", topic.topic, problem));
  const std::string type = entry.required_text("type", "\"SurrogateSample\"");
  topic.type = msg::find_descriptor(type);
  if (!topic.type)
    entry.fail("type", fmt::format("is \"{}\", which is no message type: give one of {}", type,
                                   message_types()));
  if (topic.type->trailing)
    entry.fail("type",
               fmt::format("is {}, which is never bridged: a field is megabytes a sample and a "
                           "pure function of the model and the surrogate, so bridge "
                           "/breathing/surrogate (SurrogateSample) and run tidal-model on each "
                           "host (docs/multi-host.md)",
                           topic.type->name));
  const std::string delivery = entry.choice("qos", delivery_name(default_delivery(*topic.type)),
                                            {"stream", "reliable", "latched"});
  topic.delivery = delivery == "stream"     ? Delivery::Stream
                   : delivery == "reliable" ? Delivery::Reliable
                                            : Delivery::Latched;
  topic.depth = std::int32_t(entry.integer("depth", default_depth(topic.delivery), 1, 10'000));
  return topic;
}

}  // namespace

Delivery default_delivery(const msg::Descriptor& type) {
  if (type.name == "ModelInfo" || type.name == "ProcessStatus") return Delivery::Latched;
  if (type.name == "SurrogateSample") return Delivery::Reliable;
  return Delivery::Stream;
}

std::int32_t default_depth(Delivery delivery) {
  switch (delivery) {
    case Delivery::Stream:
      return 5;
    case Delivery::Reliable:
      return 50;
    case Delivery::Latched:
      return 1;
  }
  return 1;
}

const char* delivery_name(Delivery delivery) {
  switch (delivery) {
    case Delivery::Stream:
      return "stream";
    case Delivery::Reliable:
      return "reliable";
    case Delivery::Latched:
      return "latched";
  }
  return "?";
}

BridgeConfig load_config(const std::filesystem::path& file) {
  const toml::table root =
      config::read_file(file, "give tidal-bridge's TOML file (docs/multi-host.md)");
  BridgeConfig config;
  config.file = file;
  const Section top(file, root, "", {"dds", "out", "in"});
  if (const toml::table* dds = top.table("dds"))
    config.dds = parse_dds(
        file, Section(file, *dds, "dds", {"domain_id", "peers", "interface", "cyclone_config"}));
  std::map<std::string, std::string> first_seen;  // topic → where it was first bridged
  for (const auto& [key, direction] : {std::pair{"out", Direction::Out}, {"in", Direction::In}}) {
    const toml::node* node = root.get(key);
    if (!node) continue;
    const toml::array* entries = node->as_array();
    if (!entries || !entries->is_array_of_tables())
      top.fail(key, fmt::format("must be tables written [[{}]], one per topic", key));
    for (const toml::node& element : *entries) {
      const Section entry(file, *element.as_table(), fmt::format("[{}]", key),
                          {"topic", "type", "qos", "depth"});
      BridgedTopic topic = parse_topic(entry, direction);
      const std::string here =
          fmt::format("{} ([[{}]])", config::where(file, element.source()), key);
      if (const auto [seen, fresh] = first_seen.emplace(topic.topic, here); !fresh)
        entry.fail("topic",
                   fmt::format("is \"{}\", which {} bridges already: a topic goes one way, and "
                               "bridging it both ways would loop",
                               topic.topic, seen->second));
      config.topics.push_back(std::move(topic));
    }
  }
  if (config.topics.empty())
    throw ConfigError(
        fmt::format("{}: bridges no topic: add [[out]] (bus to DDS) or [[in]] (DDS "
                    "to bus) tables, e.g.\n{}",
                    file.string(), kExampleTopic));
  return config;
}

std::string cyclone_configuration(const DdsSettings& dds, const std::string& environment) {
  std::vector<std::string> parts;
  if (!environment.empty()) parts.push_back(environment);
  if (!dds.peers.empty() || !dds.network_interface.empty()) {
    std::string general;
    if (!dds.network_interface.empty())
      general += fmt::format("<Interfaces><NetworkInterface name=\"{}\"/></Interfaces>",
                             dds.network_interface);
    std::string discovery;
    if (!dds.peers.empty()) {
      // Unicast discovery needs well-known ports: a participant index per process.
      general += "<AllowMulticast>false</AllowMulticast>";
      discovery = "<Discovery><ParticipantIndex>auto</ParticipantIndex><Peers>";
      for (const std::string& peer : dds.peers)
        discovery += fmt::format("<Peer address=\"{}\"/>", peer);
      discovery += "</Peers></Discovery>";
    }
    parts.push_back(
        fmt::format("<CycloneDDS><Domain Id=\"any\"><General>{}</General>{}</Domain></CycloneDDS>",
                    general, discovery));
  }
  if (!dds.cyclone_config.empty()) parts.push_back("file://" + dds.cyclone_config.string());
  return fmt::format("{}", fmt::join(parts, ","));
}

}  // namespace tidal::services::bridge
