#include "launch/supervisor.hpp"

#include <fmt/format.h>
#include <poll.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <map>
#include <optional>
#include <thread>

#include "base/clock.hpp"
#include "bus/discovery.hpp"
#include "bus/names.hpp"
#include "bus/publisher.hpp"
#include "bus/segment.hpp"
#include "launch/child.hpp"
#include "msg/process_status.hpp"

namespace tidal::launch {
namespace {

using Clock = std::chrono::steady_clock;
using msg::ProcessEntry;
using namespace std::chrono_literals;

constexpr auto kReadyPoll = 20ms;  // how often the bus is looked at for first samples
constexpr auto kRatePeriod = 1s;   // topic rates and the table
constexpr Milliseconds kTaskSigintTimeout{5000}, kTaskSigtermTimeout{5000};

double seconds_since(Clock::time_point since, Clock::time_point now) {
  return std::chrono::duration<double>(now - since).count();
}

std::string_view state_name(std::uint8_t state) {
  switch (state) {
    case ProcessEntry::STATE_WAITING:
      return "waiting";
    case ProcessEntry::STATE_STARTING:
      return "starting";
    case ProcessEntry::STATE_READY:
      return "ready";
    case ProcessEntry::STATE_EXITED:
      return "exited";
    case ProcessEntry::STATE_FAILED:
      return "failed";
    case ProcessEntry::STATE_STOPPING:
      return "stopping";
  }
  return "?";
}

// "exit code 1", "signal 9 (Killed)": how a wait status reads.
std::string ending_of(int code) {
  if (code >= 0) return fmt::format("exit code {}", code);
  return fmt::format("signal {} ({})", -code, ::strsignal(-code));
}

int exit_code_of(int status) {
  return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

// One supervised program (a process of the station, or a task) and what is known of it.
struct Watched {
  const Process* spec = nullptr;
  std::vector<std::string> environment;
  std::uint8_t state = ProcessEntry::STATE_WAITING;
  ChildProcess child;
  std::FILE* log = nullptr;
  std::string partial;    // output after its last newline
  std::string last_line;  // for the table
  Clock::time_point started{}, restart_at{}, stop_stage_at{};
  Clock::time_point stop_asked{};  // when SIGINT was sent
  std::uint64_t started_ns = 0;    // CLOCK_REALTIME at start: samples after it are its own
  bool restart_pending = false;
  bool done = false;       // ended for good: exited, failed, or stopped
  bool satisfied = false;  // those `after` it may start
  std::uint32_t restarts = 0;
  int restarts_since_stable = 0;
  Milliseconds next_delay{0};
  int exit_code = 0;
  int stop_stage = 0;  // 0 running on, 1 SIGINT sent, 2 SIGTERM sent, 3 SIGKILL sent
  std::vector<std::pair<std::string, double>> topics;  // what it publishes, samples/s

  bool running() const { return child.pid > 0; }
};

}  // namespace

struct Supervisor::State {
  Station station;
  SupervisorOptions options;
  std::vector<Watched> processes;
  std::FILE* launch_log = nullptr;
  std::optional<bus::Publisher<msg::ProcessStatus>> status;
  std::uint64_t status_seq = 0;
  bool status_changed = true;
  bool stopping = false;
  bool failed = false;  // something did not end cleanly: exit code 1
  Clock::time_point station_started{}, last_ready_poll{}, last_rates{}, last_table{};
  std::map<std::string, std::pair<std::uint64_t, Clock::time_point>> published;  // by topic

  State(Station s, SupervisorOptions o) : station(std::move(s)), options(o) {}

  ~State() {
    for (Watched& w : processes) {
      if (w.running()) {
        ::kill(-w.child.pid, SIGKILL);
        ::waitpid(w.child.pid, nullptr, 0);
      }
      close_child(w.child);
      if (w.log) std::fclose(w.log);
    }
    if (launch_log) std::fclose(launch_log);
  }

  // A line of the launcher's own: to its log, and to the output unless the table shows it.
  template <typename... Args>
  void say(fmt::format_string<Args...> format, Args&&... args) {
    const std::string line = fmt::format(format, std::forward<Args>(args)...);
    if (launch_log) fmt::print(launch_log, "{}\n", line);
    if (!options.table) {
      fmt::print(options.out, "[launch] {}\n", line);
      std::fflush(options.out);
    }
  }

  void open_logs(std::vector<Watched>& list) {
    for (Watched& w : list) {
      const std::filesystem::path file = station.run_dir / (w.spec->name + ".log");
      w.log = std::fopen(file.c_str(), "a");
      if (!w.log)
        throw LaunchError(fmt::format("cannot write {}: {}", file.string(), std::strerror(errno)));
      std::setvbuf(w.log, nullptr, _IOLBF, 0);
      w.environment = environment_of(*w.spec, station.domain);
    }
  }

  // ---- output ----

  void emit_line(Watched& w, std::string_view line) {
    fmt::print(w.log, "{}\n", line);
    w.last_line = std::string(line.substr(0, 200));
    if (w.state == ProcessEntry::STATE_STARTING && w.spec->ready == ReadyWhen::Output &&
        line.find(w.spec->ready_text) != std::string_view::npos)
      become_ready(w, Clock::now());
    if (!options.table) {
      fmt::print(options.out, "[{}] {}\n", w.spec->name, line);
      std::fflush(options.out);
    }
  }

  // Reads what is there; at its end (`final`), the last unterminated line too.
  void drain(Watched& w, bool final) {
    if (w.child.output < 0) return;
    char buffer[8192];
    while (true) {
      const ssize_t n = ::read(w.child.output, buffer, sizeof buffer);
      if (n <= 0) break;
      w.partial.append(buffer, static_cast<std::size_t>(n));
      std::size_t start = 0;
      for (std::size_t newline; (newline = w.partial.find('\n', start)) != std::string::npos;
           start = newline + 1)
        emit_line(w, std::string_view(w.partial).substr(start, newline - start));
      w.partial.erase(0, start);
    }
    if (final && !w.partial.empty()) emit_line(w, std::exchange(w.partial, {}));
  }

  // Sleeps until output, an ending or `timeout`, and reads the output.
  void wait_for_events(std::vector<Watched*> watched, Milliseconds timeout) {
    std::vector<pollfd> fds;
    for (Watched* w : watched) {
      if (w->child.output >= 0) fds.push_back({w->child.output, POLLIN, 0});
      if (w->child.exit_fd >= 0) fds.push_back({w->child.exit_fd, POLLIN, 0});
    }
    ::poll(fds.data(), fds.size(), static_cast<int>(timeout.count()));
    for (Watched* w : watched) drain(*w, false);
  }

  // ---- starting and ending ----

  void start(Watched& w, Clock::time_point now) {
    w.child = start_child(*w.spec, w.environment);
    w.started = now;
    w.started_ns = realtime_ns();
    w.restart_pending = false;
    w.stop_stage = 0;
    w.topics.clear();
    w.state = ProcessEntry::STATE_STARTING;
    status_changed = true;
    fmt::print(w.log, "[launch] started {} (pid {})\n", w.spec->program.string(), w.child.pid);
    say("{}: started (pid {}{})", w.spec->name, w.child.pid,
        w.restarts > 0 ? fmt::format(", restart {}", w.restarts) : "");
    if (w.spec->ready == ReadyWhen::Started) become_ready(w, now);
  }

  void become_ready(Watched& w, Clock::time_point now) {
    w.state = ProcessEntry::STATE_READY;
    w.satisfied = true;
    status_changed = true;
    say("{}: ready after {:.3f} s", w.spec->name, seconds_since(w.started, now));
  }

  // Collects `w`'s ending if it has ended; true then.
  bool reap(Watched& w) {
    if (!w.running()) return false;
    int status = 0;
    if (::waitpid(w.child.pid, &status, WNOHANG) != w.child.pid) return false;
    drain(w, true);
    close_child(w.child);
    w.exit_code = exit_code_of(status);
    status_changed = true;
    return true;
  }

  // What happens to a process of the station that ended: stopped, restarted or given up on.
  void on_ended(Watched& w, Clock::time_point now) {
    const Process& spec = *w.spec;
    const bool clean = w.exit_code == 0;
    fmt::print(w.log, "[launch] ended with {}\n", ending_of(w.exit_code));
    if (stopping) {
      const bool asked = w.stop_stage > 0 && w.stop_stage < 3 &&
                         (clean || w.exit_code == -SIGINT || w.exit_code == -SIGTERM);
      if (!asked) failed = true;
      w.state = ProcessEntry::STATE_EXITED;
      w.done = true;
      say("{}: stopped with {} after {:.3f} s{}", spec.name, ending_of(w.exit_code),
          seconds_since(w.stop_asked, now),
          w.stop_stage == 3 ? " (killed at its timeout)"
          : asked           ? ""
                            : " (not a clean stop)");
      return;
    }
    if (spec.ready == ReadyWhen::Exited && clean) {
      w.state = ProcessEntry::STATE_EXITED;
      w.done = true;
      if (!w.satisfied) become_ready(w, now);
      return;
    }
    const bool again =
        spec.respawn.when == Respawn::Always || (spec.respawn.when == Respawn::OnFailure && !clean);
    if (again) {
      if (now - w.started >= spec.respawn.stable_after) {  // a stable run: from the start again
        w.restarts_since_stable = 0;
        w.next_delay = spec.respawn.delay;
      }
      if (w.restarts_since_stable < spec.respawn.max_restarts) {
        if (w.restarts_since_stable == 0) w.next_delay = spec.respawn.delay;
        w.restart_at = now + w.next_delay;
        w.restart_pending = true;
        say("{}: ended with {}; restart in {:.3f} s", spec.name, ending_of(w.exit_code),
            w.next_delay.count() / 1000.0);
        w.next_delay = std::min(w.next_delay * 2, spec.respawn.max_delay);
        ++w.restarts;
        ++w.restarts_since_stable;
        w.state = ProcessEntry::STATE_WAITING;
        return;
      }
      say("{}: ended with {}, {} restarts without a stable run ({} s): given up", spec.name,
          ending_of(w.exit_code), w.restarts_since_stable,
          spec.respawn.stable_after.count() / 1000.0);
    } else {
      say("{}: ended with {}", spec.name, ending_of(w.exit_code));
    }
    w.done = true;
    w.state = clean ? ProcessEntry::STATE_EXITED : ProcessEntry::STATE_FAILED;
    if (!clean) failed = true;
    if (spec.required) {
      say("{} is required: stopping the station", spec.name);
      begin_stop(now);
    }
  }

  Watched* find(const std::string& name) {
    for (Watched& w : processes)
      if (w.spec->name == name) return &w;
    return nullptr;
  }

  void start_due(Clock::time_point now) {
    if (stopping) return;
    for (Watched& w : processes) {
      if (w.running() || w.done) continue;
      if (w.restart_pending) {
        if (now >= w.restart_at) start(w, now);
        continue;
      }
      if (w.restarts > 0 || w.state != ProcessEntry::STATE_WAITING) continue;
      const bool after_ready =
          std::all_of(w.spec->after.begin(), w.spec->after.end(),
                      [&](const std::string& name) { return find(name)->satisfied; });
      if (after_ready) start(w, now);
    }
  }

  // ---- readiness and rates, from the bus ----

  void look_at_bus(Clock::time_point now) {
    const bool any_starting = std::any_of(processes.begin(), processes.end(), [](const Watched& w) {
      return w.state == ProcessEntry::STATE_STARTING && w.running();
    });
    const bool rates_due = now - last_rates >= kRatePeriod;
    if (!rates_due && !(any_starting && now - last_ready_poll >= kReadyPoll)) return;
    last_ready_poll = now;
    const std::vector<bus::TopicInfo> topics = bus::list_topics(bus::domain());
    for (Watched& w : processes) {
      if (w.state != ProcessEntry::STATE_STARTING || !w.running()) continue;
      const std::string wanted =
          w.spec->ready == ReadyWhen::Topic
              ? bus::TopicMapping{w.spec->remaps, w.spec->name_space}.apply(w.spec->ready_topic)
              : std::string();
      for (const bus::TopicInfo& topic : topics) {
        const bool its_own = topic.publisher_alive && topic.publisher_pid == w.child.pid &&
                             topic.published > 0 && topic.latest_publish_ns >= w.started_ns;
        if (!its_own) continue;
        if (w.spec->ready == ReadyWhen::FirstSample ||
            (w.spec->ready == ReadyWhen::Topic && topic.topic == wanted)) {
          become_ready(w, now);
          break;
        }
      }
    }
    if (rates_due) measure_rates(topics, now);
  }

  void measure_rates(const std::vector<bus::TopicInfo>& topics, Clock::time_point now) {
    last_rates = now;
    for (Watched& w : processes) w.topics.clear();
    for (const bus::TopicInfo& topic : topics) {
      if (!topic.publisher_alive) continue;
      auto& [count, when] = published[topic.topic];
      const double rate = when == Clock::time_point{} || topic.published < count
                              ? 0.0
                              : double(topic.published - count) / seconds_since(when, now);
      count = topic.published;
      when = now;
      for (Watched& w : processes)
        if (w.running() && w.child.pid == topic.publisher_pid)
          w.topics.emplace_back(topic.topic, rate);
    }
  }

  // ---- stopping ----

  Clock::time_point stop_started{};

  void begin_stop(Clock::time_point now) {
    if (stopping) return;
    stopping = true;
    stop_started = now;
    say("stopping the station");
    for (Watched& w : processes) {
      if (w.restart_pending && w.exit_code != 0) failed = true;  // it was failing, not stopped
      w.restart_pending = false;
      if (!w.running() && !w.done) {
        w.done = true;
        w.state = ProcessEntry::STATE_EXITED;
        status_changed = true;
      }
    }
  }

  // Whether a process that comes after `w` still runs (then `w` waits: reverse order).
  bool needed(const Watched& w) const {
    for (const Watched& other : processes) {
      if (!other.running()) continue;
      const auto& after = other.spec->after;
      if (std::find(after.begin(), after.end(), w.spec->name) != after.end()) return true;
    }
    return false;
  }

  void signal_stage(Watched& w, int stage, Clock::time_point now) {
    static constexpr int kSignals[] = {0, SIGINT, SIGTERM, SIGKILL};
    if (stage == 1) w.stop_asked = now;
    w.stop_stage = stage;
    w.stop_stage_at = now;
    ::kill(-w.child.pid, kSignals[stage]);
    if (stage > 1) say("{}: still running: {}", w.spec->name, stage == 2 ? "SIGTERM" : "SIGKILL");
  }

  // Sends each process its next signal when its turn or its timeout has come.
  void advance_stop(Watched& w, Milliseconds sigint_timeout, Milliseconds sigterm_timeout,
                    Clock::time_point now) {
    if (!w.running()) return;
    if (w.stop_stage == 0) {
      w.state = ProcessEntry::STATE_STOPPING;
      status_changed = true;
      signal_stage(w, 1, now);
    } else if (w.stop_stage == 1 && now - w.stop_stage_at >= sigint_timeout) {
      signal_stage(w, 2, now);
    } else if (w.stop_stage == 2 && now - w.stop_stage_at >= sigterm_timeout) {
      signal_stage(w, 3, now);
    }
  }

  void advance_stops(Clock::time_point now) {
    for (Watched& w : processes)
      if (w.running() && (w.stop_stage > 0 || !needed(w)))
        advance_stop(w, w.spec->sigint_timeout, w.spec->sigterm_timeout, now);
  }

  // ---- status ----

  void publish_status() {
    if (!status_changed || !status) return;
    status_changed = false;
    msg::ProcessStatus message;
    message.header.stamp_ns = realtime_ns();
    message.header.seq = ++status_seq;
    message.station = station.name;
    for (const Watched& w : processes) {
      ProcessEntry entry;
      entry.name = w.spec->name;
      entry.pid = w.running() ? w.child.pid : 0;
      entry.state = w.state;
      entry.restarts = w.restarts;
      entry.exit_code = w.exit_code;
      message.processes.push_back(entry);
    }
    status->publish(message);
  }

  void draw_table(Clock::time_point now) {
    if (!options.table || (now - last_table < 500ms && !status_changed)) return;
    last_table = now;
    std::string text =
        fmt::format("\x1b[H\x1b[2J{} (domain {}): {}   logs in {}\n\n", station.name, bus::domain(),
                    stopping ? "stopping" : "running", station.run_dir.string());
    text += fmt::format("{:<16} {:<9} {:>8} {:>8} {:>9}  {}\n", "PROCESS", "STATE", "PID",
                        "RESTARTS", "UPTIME", "TOPICS (samples/s)");
    for (const Watched& w : processes) {
      std::string topics;
      if (w.running())
        for (const auto& [topic, rate] : w.topics)
          topics += fmt::format("{} {:.0f}  ", topic, rate);
      text += fmt::format("{:<16} {:<9} {:>8} {:>8} {:>8.1f}s  {}\n", w.spec->name,
                          state_name(w.state), w.running() ? std::to_string(w.child.pid) : "-",
                          w.restarts, w.running() ? seconds_since(w.started, now) : 0.0, topics);
      if (!w.last_line.empty()) text += fmt::format("    {}\n", w.last_line.substr(0, 100));
    }
    std::fputs(text.c_str(), options.out);
    std::fflush(options.out);
  }

  // ---- tasks ----

  // Runs one task to its end; false when it failed or was interrupted.
  bool run_task(Watched& w, const std::atomic<bool>& stop) {
    if (up_to_date(*w.spec)) {
      say("task {}: up to date, skipped", w.spec->name);
      return true;
    }
    start(w, Clock::now());
    while (!reap(w)) {
      const Clock::time_point now = Clock::now();
      if (stop && w.stop_stage == 0) say("task {}: interrupted", w.spec->name);
      if (stop) advance_stop(w, kTaskSigintTimeout, kTaskSigtermTimeout, now);
      wait_for_events({&w}, 100ms);
    }
    w.done = true;
    if (w.exit_code == 0 && !stop) {
      say("task {}: done in {:.1f} s", w.spec->name, seconds_since(w.started, Clock::now()));
      return true;
    }
    say("task {}: ended with {}; its output: {}", w.spec->name, ending_of(w.exit_code),
        (station.run_dir / (w.spec->name + ".log")).string());
    return false;
  }

  // ---- the end ----

  // Removes the segments of this domain whose publisher is gone (killed ones), as
  // `tidal doctor --clean` would; returns those it could not.
  std::size_t remove_stale_segments() {
    std::size_t left = 0;
    for (const bus::TopicInfo& topic : bus::list_topics(bus::domain())) {
      if (topic.publisher_alive || !topic.problem.empty()) {
        ++left;
        say("left in /dev/shm: {} ({})", topic.path,
            topic.problem.empty() ? topic.publisher : topic.problem);
        continue;
      }
      std::string problem;
      if (auto segment = bus::Segment::open(topic.path, bus::Access::Write, problem);
          segment && segment->try_lock_publisher())
        segment->retire();
    }
    return left;
  }

  // Until every process has ended for good, or a stop has run its course.
  void supervise(const std::atomic<bool>& stop) {
    station_started = Clock::now();
    while (true) {
      const Clock::time_point now = Clock::now();
      const bool over = options.duration.count() > 0 && now - station_started >= options.duration;
      if (!stopping && (stop || over)) {
        if (over) say("{:.1f} s are over", options.duration.count() / 1000.0);
        begin_stop(now);
      }
      for (Watched& w : processes)
        if (reap(w)) on_ended(w, now);
      start_due(now);
      look_at_bus(now);
      if (stopping) advance_stops(now);
      const bool all_done = std::all_of(processes.begin(), processes.end(),
                                        [](const Watched& w) { return w.done && !w.running(); });
      draw_table(now);
      publish_status();
      if (all_done) break;
      std::vector<Watched*> watched;
      for (Watched& w : processes) watched.push_back(&w);
      wait_for_events(watched, kReadyPoll);
    }
  }
};

Supervisor::Supervisor(Station station, SupervisorOptions options)
    : state_(std::make_unique<State>(std::move(station), options)) {}

Supervisor::~Supervisor() = default;

int Supervisor::run(const std::atomic<bool>& stop) {
  State& s = *state_;
  std::error_code error;
  std::filesystem::create_directories(s.station.run_dir, error);
  const std::filesystem::path launch_log = s.station.run_dir / "launch.log";
  s.launch_log = std::fopen(launch_log.c_str(), "a");
  if (error || !s.launch_log)
    throw LaunchError(fmt::format("cannot write the run folder {}: {}", s.station.run_dir.string(),
                                  error ? error.message() : std::strerror(errno)));
  std::setvbuf(s.launch_log, nullptr, _IOLBF, 0);
  std::vector<Watched> tasks(s.station.tasks.size());
  for (std::size_t i = 0; i < tasks.size(); ++i) tasks[i].spec = &s.station.tasks[i];
  s.processes.resize(s.station.processes.size());
  for (std::size_t i = 0; i < s.processes.size(); ++i)
    s.processes[i].spec = &s.station.processes[i];
  s.open_logs(tasks);
  s.open_logs(s.processes);
  s.say("station {} on domain {}, logs in {}", s.station.name, bus::domain(),
        s.station.run_dir.string());
  for (Watched& task : tasks) {
    const bool done = s.run_task(task, stop);
    if (task.log) std::fclose(std::exchange(task.log, nullptr));
    if (!done) return 1;
  }
  s.status.emplace("/station/status");
  s.supervise(stop);
  s.status.reset();  // its segment goes
  const std::size_t left = s.remove_stale_segments();
  const bool clean = !s.failed && left == 0;
  s.say("stopped{}", clean ? " cleanly" : ": not cleanly (see above)");
  return clean ? 0 : 1;
}

}  // namespace tidal::launch
