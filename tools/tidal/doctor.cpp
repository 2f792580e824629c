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
  std::string done;  // what --clean did: "removed", "cleared", or empty
  bool ours = true;  // false: not Tidal's file, reported but never touched nor counted
};

// A file named like a segment that is not one: Tidal's own damaged files are removed, anything
// else is left to whoever made it.
void examine_invalid(const std::string& path, const std::string& problem, bool clean,
                     std::vector<Finding>& findings) {
  if (!bus::is_damaged_segment_file(path)) {
    findings.push_back({path, fmt::format("{}; left alone", problem), "", false});
    return;
  }
  Finding f{path, problem, ""};
  if (clean && ::unlink(path.c_str()) == 0) f.done = "removed";
  findings.push_back(f);
}

void examine(const std::filesystem::path& file, bool clean, std::vector<Finding>& findings) {
  const std::string path = file.string();
  std::string problem;
  auto segment = bus::Segment::open(path, bus::Access::Write, problem);
  if (!segment) {
    if (!problem.empty()) examine_invalid(path, problem, clean, findings);
    return;  // else removed meanwhile
  }
  bus::SegmentHeader& h = segment->header();
  if (!segment->publisher_alive()) {
    Finding f{path,
              fmt::format("topic {} ({}) of {}, which is gone; {} samples", h.topic, h.type_name,
                          bus::describe(h.publisher.load()), bus::seq_of(h.latest.load())),
              ""};
    // The publisher lock is the claim: a restarted publisher taking the topic over at this
    // moment wins or loses whole.
    if (clean && segment->try_lock_publisher()) {
      segment->retire();
      f.done = "removed";
    }
    findings.push_back(f);
    return;
  }
  if (const std::uint32_t dead = segment->dead_reader_count(); dead > 0) {
    Finding f{
        path,
        fmt::format("topic {}: {} reader(s) gone without returning their borrows", h.topic, dead),
        ""};
    if (clean && segment->reclaim_dead_readers() > 0) f.done = "cleared";
    findings.push_back(f);
  }
}

// Folders, links and other files named like segments are never Tidal's.
void examine_entry(const std::filesystem::directory_entry& entry, bool clean,
                   std::vector<Finding>& findings) {
  std::error_code error;
  if (!entry.is_regular_file(error) || entry.is_symlink(error)) {
    findings.push_back({entry.path().string(),
                        "not a regular file, so not a Tidal segment; left alone (remove it if "
                        "nothing else uses it)",
                        "", false});
    return;
  }
  examine(entry.path(), clean, findings);
}

int doctor(bool clean, bool as_json, bool all_domains) {
  std::vector<Finding> findings;
  std::error_code error;
  const std::string prefix = all_domains ? "tidal." : bus::segment_prefix(bus::domain());
  for (const auto& file : std::filesystem::directory_iterator(bus::kShmDir, error))
    if (file.path().filename().string().starts_with(prefix)) examine_entry(file, clean, findings);
  if (error) throw Failure(fmt::format("cannot read {}: {}", bus::kShmDir, error.message()));

  std::size_t left = 0;
  for (const auto& f : findings) left += f.ours && f.done.empty() ? 1 : 0;
  if (as_json) {
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& f : findings)
      rows.push_back({{"path", f.path},
                      {"problem", f.what},
                      {"cleaned", !f.done.empty()},
                      {"action", f.done.empty() ? "none" : f.done},
                      {"tidal_file", f.ours}});
    fmt::print("{}\n", rows.dump());
  } else if (findings.empty()) {
    fmt::print("{}: nothing stale\n", bus::kShmDir);
  } else {
    for (const auto& f : findings)
      fmt::print("{:<7} {}: {}\n",
                 !f.ours          ? "foreign"
                 : f.done.empty() ? "found"
                                  : f.done,
                 f.path, f.what);
    if (left > 0 && !clean) fmt::print("`tidal doctor --clean` cleans them up\n");
  }
  std::fflush(stdout);  // before the failure line on stderr
  return left == 0 ? 0 : 1;
}

void add_doctor_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "doctor",
      "Find segments of dead publishers, borrows of dead readers and damaged or foreign files in "
      "/dev/shm (this TIDAL_DOMAIN's, or all)");
  static bool clean = false;
  static bool as_json = false;
  static bool all_domains = false;
  cmd->add_flag("--clean", clean,
                "Remove dead publishers' segments and Tidal's damaged files, free dead readers' "
                "borrows; files that are not Tidal's are only reported");
  cmd->add_flag("--json", as_json, "One JSON array of findings");
  cmd->add_flag("--all-domains", all_domains,
                "Look at every domain's segments, not only TIDAL_DOMAIN's");
  cmd->callback([] {
    if (doctor(clean, as_json, all_domains) != 0) throw Failure("stale shared memory found");
  });
}

const Verb doctor_verb{"doctor", add_doctor_command};

}  // namespace

}  // namespace tidal::cli
