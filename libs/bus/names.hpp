// Topic names, domains and the shared-memory files they map to.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace tidal::bus {

// TIDAL_DOMAIN, or "0" when it is unset or empty. Processes see each other's topics only
// within one domain. Throws Error when TIDAL_DOMAIN is not a domain name (domain_error), so
// that two mistyped domains never meet in one.
std::string domain();

// Empty when `domain` is valid (1 to 64 of [A-Za-z0-9_-]), otherwise what is wrong with it.
std::string domain_error(std::string_view domain);

// Empty when `topic` is valid ("/model/field": '/'-separated words of [A-Za-z0-9_]),
// otherwise what is wrong with it.
std::string topic_error(std::string_view topic);

// How a process's topic names map onto the bus, so that a launcher can rename any process's
// topics without flags: TIDAL_REMAP="/a=/b,/c=/d" renames /a to /b and /c to /d (whole names),
// and TIDAL_NAMESPACE="/trainee2" puts every other name under /trainee2 (/model/field becomes
// /trainee2/model/field). A remap's target is taken as it is, never put under the namespace.
// Publishers and subscribers apply it to the names they are given.
struct TopicMapping {
  std::vector<std::pair<std::string, std::string>> remaps;  // from, to
  std::string name_space;                                   // empty, or a valid topic name

  // The bus name of `topic`.
  std::string apply(std::string_view topic) const;
};

// The mapping of these variables' values; throws Error naming TIDAL_REMAP or TIDAL_NAMESPACE
// and what to write when a value is not a comma-separated list of /from=/to or a topic name.
TopicMapping parse_topic_mapping(std::string_view remap, std::string_view name_space);
// The mapping of this process's environment (empty when neither variable is set).
TopicMapping topic_mapping();
// The bus name of `topic` under this process's TIDAL_REMAP and TIDAL_NAMESPACE.
inline std::string mapped_topic(std::string_view topic) {
  return topic_mapping().apply(topic);
}

// Where the segment of `topic` lives: /dev/shm/tidal.<domain>.<words joined by '.'>.
std::string segment_path(std::string_view topic, std::string_view domain);
inline std::string segment_path(std::string_view topic) {
  return segment_path(topic, domain());
}

// The folder all segments live in (/dev/shm) and the file-name prefix of one domain.
inline constexpr std::string_view kShmDir = "/dev/shm";
std::string segment_prefix(std::string_view domain);

// The topic a segment file name stands for, if it is one of `domain`'s segment names.
std::optional<std::string> topic_of_file(std::string_view file_name, std::string_view domain);

}  // namespace tidal::bus
