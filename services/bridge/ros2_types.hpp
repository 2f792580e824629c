// How ROS 2 names and identifies a Tidal topic and message type on DDS, so that a ROS 2 node
// (rmw_cyclonedds, rmw_fastrtps) and `ros2 topic` see Tidal's topics as their own:
//
//   dds_topic_name("/breathing/surrogate")   // "rt/breathing/surrogate"
//   dds_type_name(SurrogateSample)           // "tidal_msgs::msg::dds_::SurrogateSample_"
//   type_hash(SurrogateSample)               // "RIHS01_42e6…", as rosidl computes it (REP 2011)
//   type_hash_user_data(SurrogateSample)     // "typehash=RIHS01_42e6…;", an endpoint's USER_DATA
//
// Pure functions of their arguments; any thread.
#pragma once

#include <string>
#include <string_view>

#include "msg/descriptor.hpp"

namespace tidal::services::bridge {

// The DDS topic of a ROS 2 topic: "rt" + its name.
std::string dds_topic_name(std::string_view topic);

// The DDS type name of a message type: "tidal_msgs/msg/ModelInfo" becomes
// "tidal_msgs::msg::dds_::ModelInfo_".
std::string dds_type_name(const msg::Descriptor& type);

// The type description rosidl hashes: {"type_description": …, "referenced_type_descriptions":
// […]} as Python's json.dumps writes it (separators ", " and ": "), default values left out,
// referenced types (nested ones, transitively) sorted by name.
std::string type_description_json(const msg::Descriptor& type);

// "RIHS01_" + the SHA-256 of type_description_json(type) in lower-case hex.
std::string type_hash(const msg::Descriptor& type);

// The USER_DATA a ROS 2 Jazzy endpoint announces its type hash in: "typehash=<hash>;".
std::string type_hash_user_data(const msg::Descriptor& type);

}  // namespace tidal::services::bridge
