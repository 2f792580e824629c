#include "bus/discovery.hpp"

#include <algorithm>
#include <filesystem>

#include "bus/names.hpp"
#include "bus/process.hpp"
#include "bus/segment.hpp"

namespace tidal::bus {

TopicInfo inspect_segment(const std::string& path) {
  TopicInfo info;
  info.path = path;
  std::string problem;
  auto segment = Segment::open(path, Access::Read, problem);
  if (!segment) {
    info.problem = problem.empty() ? "removed while being read" : problem;
    return info;
  }
  const SegmentHeader& h = segment->header();
  info.topic = h.topic;
  info.type_name = h.type_name;
  info.schema_hash = h.schema_hash;
  const ProcessId publisher = h.publisher.load();
  info.publisher_pid = static_cast<pid_t>(publisher.pid);
  info.publisher = describe(publisher);
  const std::uint64_t ours = self_process().pid_namespace;  // 0: unreadable, taken as ours
  info.publisher_here =
      publisher.pid_namespace == 0 || ours == 0 || publisher.pid_namespace == ours;
  info.publisher_alive = segment->publisher_alive();
  info.retired = h.retired.load() != 0;
  const std::uint64_t latest = h.latest.load();
  info.published = seq_of(latest);
  // Racing the publisher, this may read a newer sample's time: still that of a sample.
  if (latest != 0 && slot_of(latest) < h.slot_count)
    info.latest_publish_ns = segment->slot(slot_of(latest)).publish_ns;
  info.readers = segment->reader_count();
  info.dead_readers = segment->dead_reader_count();
  info.slots = h.slot_count;
  info.payload_bytes = h.slot_stride - sizeof(SlotHeader);
  info.segment_bytes = h.segment_bytes;
  return info;
}

std::vector<TopicInfo> list_topics(std::string_view domain) {
  std::vector<TopicInfo> topics;
  std::error_code error;
  for (const auto& file : std::filesystem::directory_iterator(kShmDir, error)) {
    const std::string name = file.path().filename().string();
    auto topic = topic_of_file(name, domain);
    if (!topic) continue;
    TopicInfo info = inspect_segment(file.path().string());
    if (info.topic.empty()) info.topic = *topic;
    topics.push_back(std::move(info));
  }
  std::sort(topics.begin(), topics.end(),
            [](const TopicInfo& a, const TopicInfo& b) { return a.topic < b.topic; });
  return topics;
}

}  // namespace tidal::bus
