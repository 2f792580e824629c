// Turns checked message specs into C++ headers, their descriptors, and the canonical schema
// text that MCAP (schema encoding `ros2msg`) and Foxglove read.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "parse.hpp"

namespace tidal::msggen {

struct Options {
  std::string package = "tidal_msgs";        // ROS 2 package: type names are package/msg/Name
  std::string cpp_namespace = "tidal::msg";  // tidal::msg or a namespace inside it
  std::string include_prefix = "msg";        // generated headers include each other as prefix/x.hpp
};

struct GeneratedFile {
  std::string name;  // file name inside the output folder
  std::string content;
};

// The ros2msg text of `spec`: its declarations without comments, nested types named
// `package/Name`, then each dependency once after a line of 80 '=' and `MSG: package/Name`.
// `messages` must have passed check_package.
std::string schema_text(const MessageSpec& spec, const std::vector<MessageSpec>& messages,
                        std::string_view package);

// One header per message (snake_case.hpp), all.hpp and descriptors.cpp.
std::vector<GeneratedFile> generate(const std::vector<MessageSpec>& messages,
                                    const Options& options);

}  // namespace tidal::msggen
