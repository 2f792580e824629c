// tidal doctor [--clean]: what crashed processes left in /dev/shm, and removing it.
#include <fmt/format.h>
#include <unistd.h>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/process.hpp"
#include "bus/segment.hpp"
#include "cli.hpp"

namespace tidal::cli {
namespace {

struct Finding {
  std::string path;
  std::string what;
  bool cleaned = false;
};

void examine(const std::filesystem::path& file, bool clean, std::vector<Finding>& findings) {
  const std::string path = file.string();
  std::string problem;
  auto segment = bus::Segment::open(path, problem);
  if (!segment) {
    if (problem.empty()) return;  // removed meanwhile
    Finding f{path, fmt::format("foreign or damaged file: {}", problem)};
    f.cleaned = clean && ::unlink(path.c_str()) == 0;
    findings.push_back(f);
    return;
  }
  bus::SegmentHeader& h = segment->header();
  bus::Owner publisher = h.publisher.load();
  if (publisher != bus::kReclaiming && !bus::is_alive(publisher)) {
    Finding f{path, fmt::format("topic {} ({}) of publisher {}, which is gone; {} samples", h.topic,
                                h.type_name, bus::pid_of(publisher), bus::seq_of(h.latest.load()))};
    // Claim it first: a restarted publisher taking it over at this moment wins or loses whole.
    if (clean && h.publisher.compare_exchange_strong(publisher, bus::kReclaiming)) {
      segment->retire();
      f.cleaned = true;
    }
    findings.push_back(f);
    return;
  }
  const bus::TopicInfo info = bus::inspect_segment(path);
  if (info.dead_readers > 0) {
    Finding f{path, fmt::format("topic {}: {} reader(s) gone without returning their borrows",
                                h.topic, info.dead_readers)};
    f.cleaned = clean && segment->reclaim_dead_readers() > 0;
    findings.push_back(f);
  }
}

int doctor(bool clean, bool as_json) {
  std::vector<Finding> findings;
  std::error_code error;
  for (const auto& file : std::filesystem::directory_iterator(bus::kShmDir, error))
    if (file.path().filename().string().starts_with("tidal."))
      examine(file.path(), clean, findings);
  if (error) throw Failure(fmt::format("cannot read {}: {}", bus::kShmDir, error.message()));

  std::size_t left = 0;
  for (const auto& f : findings) left += f.cleaned ? 0 : 1;
  if (as_json) {
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& f : findings)
      rows.push_back({{"path", f.path}, {"problem", f.what}, {"cleaned", f.cleaned}});
    fmt::print("{}\n", rows.dump());
  } else if (findings.empty()) {
    fmt::print("{}: nothing stale\n", bus::kShmDir);
  } else {
    for (const auto& f : findings)
      fmt::print("{} {}: {}\n", f.cleaned ? "removed" : "found  ", f.path, f.what);
    if (left > 0 && !clean) fmt::print("`tidal doctor --clean` removes them\n");
  }
  std::fflush(stdout);  // before the failure line on stderr
  return left == 0 ? 0 : 1;
}

void add_doctor_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "doctor",
      "Find segments of dead publishers, borrows of dead readers and foreign files in /dev/shm");
  static bool clean = false;
  static bool as_json = false;
  cmd->add_flag("--clean", clean, "Remove what is found");
  cmd->add_flag("--json", as_json, "One JSON array of findings");
  cmd->callback([] {
    if (doctor(clean, as_json) != 0) throw Failure("stale shared memory found");
  });
}

const Verb doctor_verb{"doctor", add_doctor_command};

}  // namespace

}  // namespace tidal::cli
