// Topic names, domains and the shared-memory files they map to.
#pragma once

#include <optional>
#include <string>
#include <string_view>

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
