// What topics exist, read from the segments in /dev/shm (no daemon to ask).
#pragma once

#include <sys/types.h>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace tidal::bus {

struct TopicInfo {
  std::string topic;
  std::string path;
  std::string type_name;
  std::uint64_t schema_hash = 0;
  pid_t publisher_pid = 0;              // in the publisher's own PID namespace
  std::string publisher;                // "process 1234", naming another PID namespace if it is one
  bool publisher_here = false;          // publisher_pid names a process of our PID namespace
  bool publisher_alive = false;         // the kernel still holds its lock
  bool retired = false;                 // its publisher left; readers attach anew by name
  std::uint64_t published = 0;          // sequence number of the newest sample
  std::uint64_t latest_publish_ns = 0;  // CLOCK_REALTIME of the newest sample; 0 before any
  std::uint32_t readers = 0;            // reader entries in use, dead ones included
  std::uint32_t dead_readers = 0;
  std::uint32_t slots = 0;
  std::uint64_t payload_bytes = 0;  // room for one sample
  std::uint64_t segment_bytes = 0;
  std::string problem;  // set when the file is named like a segment but is not a valid one
};

// Reads one segment file; `problem` says what is wrong if it is not a valid segment.
TopicInfo inspect_segment(const std::string& path);

// Every segment file of `domain`, sorted by topic.
std::vector<TopicInfo> list_topics(std::string_view domain);

}  // namespace tidal::bus
