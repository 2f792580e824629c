#include "harness.hpp"

#include <fmt/format.h>
#include <immintrin.h>
#include <linux/futex.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <exception>
#include <new>
#include <span>
#include <thread>

#include "base/percentile.hpp"

namespace tidal::bench {
namespace {

using namespace std::chrono_literals;

sigset_t original_mask;
bool interrupt_seen = false;

// How long a process of a row waits for its peer within a turn before it calls the row failed.
constexpr auto kPatience = 20s;
// How long it waits for its turn (the other rows' batches come first), and how long the
// benchmark waits for one turn (the first one writes every slot or chunk).
constexpr auto kTurnPatience = 300s;
constexpr auto kBatchPatience = 120s;
// Marks a recorded latency of a message the reader read on another CPU than the publisher's.
constexpr std::uint64_t kCrossCpu = std::uint64_t{1} << 63;

void futex_wait(std::atomic<std::uint32_t>& word, std::uint32_t expected,
                std::chrono::nanoseconds timeout) {
  const timespec relative{static_cast<time_t>(timeout.count() / 1'000'000'000),
                          static_cast<long>(timeout.count() % 1'000'000'000)};
  ::syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&word), FUTEX_WAIT, expected, &relative,
            nullptr, 0);
}

void futex_wake(std::atomic<std::uint32_t>& word) {
  ::syscall(SYS_futex, reinterpret_cast<std::uint32_t*>(&word), FUTEX_WAKE, INT_MAX, nullptr,
            nullptr, 0);
}

// Raises a futex word and wakes who sleeps on it.
void publish_counter(std::atomic<std::uint32_t>& word, std::uint32_t value) {
  word.store(value);
  futex_wake(word);
}

// Sleeps (futex) until `word` reaches `target`; false when the row failed or it took too long.
bool sleep_until_reaches(Control& control, std::atomic<std::uint32_t>& word, std::uint32_t target,
                         const char* what, std::chrono::seconds patience = kTurnPatience) {
  const std::uint64_t deadline_ns =
      monotonic_ns() + static_cast<std::uint64_t>(std::chrono::nanoseconds(patience).count());
  while (true) {
    const std::uint32_t now = word.load();
    if (now >= target) return true;
    if (control.failed.load() != 0) return false;
    if (monotonic_ns() > deadline_ns) {
      control.fail(fmt::format("{} took more than {} s", what, patience.count()));
      return false;
    }
    futex_wait(word, now, 100ms);
  }
}

// Waits until `done()` holds, for a peer that answers within microseconds: spins for the
// first 20 us, then looks every ~10 us, leaving the CPU to the peer (there are only two).
template <typename Done>
bool wait_until(Control& control, Done done, const char* what) {
  Spin spin(control, kPatience);
  const std::uint64_t spin_until_ns = monotonic_ns() + 20'000;
  while (!done()) {
    if (!spin.again()) {
      if (spin.expired())
        control.fail(fmt::format("{} took more than {} s", what, kPatience.count()));
      return false;
    }
    if (monotonic_ns() > spin_until_ns) std::this_thread::sleep_for(10us);
  }
  return true;
}

[[noreturn]] void exit_child(const Control& control) {
  std::fflush(nullptr);
  // exit, not _exit: iceoryx's runtime says goodbye to RouDi in its static destructor.
  std::exit(control.failed.load() != 0 ? 1 : 0);
}

void publish_all(Transport& transport, const Run& run, Control& control) {
  std::unique_ptr<Sender> sender = transport.open_sender(run);
  publish_counter(control.publisher_ready, 1);
  if (!sleep_until_reaches(control, control.reader_ready, 1, "the reader's set-up", kBatchPatience))
    return;
  if (!sender->wait_for_reader(control)) return;
  publish_counter(control.connected, 1);
  for (std::uint32_t turn = 0; turn < run.batches(); ++turn) {
    if (!sleep_until_reaches(control, control.go, turn + 1, "waiting for a turn")) return;
    // The reader is listening again before the turn's first message goes out.
    if (!sleep_until_reaches(control, control.reader_turn, turn + 1, "the reader's turn")) return;
    for (std::uint64_t i = run.batch_begin(turn); i < run.batch_end(turn); ++i) {
      if (run.measure == Measure::Latency) {
        // One message in flight: the publisher sleeps until the reader is done with the last
        // one, and `gap` more, so that an event-driven reader sleeps again when this one comes.
        if (!sleep_until_reaches(control, control.acks, static_cast<std::uint32_t>(i),
                                 "a message's acknowledgement", kPatience))
          return;
        std::this_thread::sleep_for(run.gap);
      } else if (!wait_until(
                     control, [&] { return i - control.handled.load() < run.window; },
                     "the reader's progress")) {
        return;
      }
      const std::uint64_t before = monotonic_ns();
      if (!sender->send(i, i < run.warmup, control)) return;
      if (run.measure == Measure::Latency && i >= run.warmup)
        control.send_ns(run.count)[i - run.warmup] = monotonic_ns() - before;
    }
    if (!sleep_until_reaches(control, control.acks, static_cast<std::uint32_t>(run.batch_end(turn)),
                             "the turn's last acknowledgement", kPatience))
      return;
    publish_counter(control.done, turn + 1);
  }
}

void read_all(Transport& transport, const Run& run, Control& control) {
  if (!sleep_until_reaches(control, control.publisher_ready, 1, "the publisher's set-up",
                           kBatchPatience))
    return;
  std::unique_ptr<Receiver> receiver = transport.open_receiver(run);
  publish_counter(control.reader_ready, 1);
  std::uint64_t* latencies = control.latencies_ns();
  for (std::uint32_t turn = 0; turn < run.batches(); ++turn) {
    if (!sleep_until_reaches(control, control.go, turn + 1, "waiting for a turn")) return;
    publish_counter(control.reader_turn, turn + 1);
    const std::uint64_t first_recorded = std::max(run.batch_begin(turn), run.warmup);
    for (std::uint64_t i = run.batch_begin(turn); i < run.batch_end(turn); ++i) {
      Received got;
      if (!receiver->receive(got, control)) return;
      if (got.seq != i || got.tail_seq != i) {
        control.fail(fmt::format("reader: expected message {}, got head {} and tail {}", i, got.seq,
                                 got.tail_seq));
        return;
      }
      if (run.measure == Measure::Latency) {
        if (i >= run.warmup) {
          const std::uint64_t ns =
              got.receive_ns > got.stamp_ns ? got.receive_ns - got.stamp_ns : 0;
          const bool cross = got.reader_cpu != got.publisher_cpu;
          latencies[i - run.warmup] = ns | (cross ? kCrossCpu : 0);
        }
        control.handled.store(i + 1);
        publish_counter(control.acks, static_cast<std::uint32_t>(i + 1));
      } else {
        if (i == first_recorded) control.turn_first_stamp_ns = got.stamp_ns;
        if (i + 1 == run.batch_end(turn))
          control.throughput_ns += got.receive_ns - control.turn_first_stamp_ns;
        control.handled.store(i + 1);
        if (i + 1 == run.batch_end(turn))
          publish_counter(control.acks, static_cast<std::uint32_t>(i + 1));
      }
    }
  }
}

template <typename Body>
pid_t fork_child(Control& control, Body body) {
  const pid_t pid = ::fork();
  if (pid != 0) return pid;
  restore_signals();
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // never outlive the benchmark
  ::prctl(PR_SET_TIMERSLACK, 1000);    // sleeps of 1 us precision, not the default 50 us
  try {
    body();
  } catch (const std::exception& e) {
    control.fail(e.what());
  } catch (...) {
    control.fail("unknown exception");
  }
  exit_child(control);
}

std::string describe_status(const char* who, int status) {
  if (WIFEXITED(status)) return fmt::format("{} exited with status {}", who, WEXITSTATUS(status));
  if (WIFSIGNALED(status))
    return fmt::format("{} was killed by signal {} ({})", who, WTERMSIG(status),
                       ::strsignal(WTERMSIG(status)));
  return fmt::format("{} ended with wait status {}", who, status);
}

double percentile_us(const std::vector<std::uint64_t>& sorted, double q) {
  return static_cast<double>(nearest_rank(std::span<const std::uint64_t>(sorted), q)) / 1000.0;
}

// One row's processes and shared block, as the benchmark process sees them.
struct Pair {
  Transport* transport = nullptr;
  const Run* run = nullptr;
  Control* control = nullptr;
  std::size_t bytes = 0;
  pid_t reader = -1, publisher = -1;
  int reader_status = 0, publisher_status = 0;
  bool reader_done = true, publisher_done = true;
  std::string error;  // set: this row is out

  bool active() const { return error.empty(); }
  void reap() {
    if (!reader_done && ::waitpid(reader, &reader_status, WNOHANG) == reader) reader_done = true;
    if (!publisher_done && ::waitpid(publisher, &publisher_status, WNOHANG) == publisher)
      publisher_done = true;
  }
  // Ends the row: kills what still runs and keeps the first reason.
  void stop(const std::string& why) {
    if (error.empty()) error = control->failed.load() != 0 ? std::string(control->error) : why;
    if (!reader_done) ::kill(reader, SIGKILL);
    if (!publisher_done) ::kill(publisher, SIGKILL);
    if (!reader_done) ::waitpid(reader, &reader_status, 0);
    if (!publisher_done) ::waitpid(publisher, &publisher_status, 0);
    reader_done = publisher_done = true;
  }
  // Why the row cannot go on, or empty: a failure it reported, or a process that crashed (a
  // process exits 0 only when it got through all its messages).
  std::string trouble() {
    reap();
    if (control->failed.load() != 0) return control->error;
    if (reader_done && reader_status != 0) return describe_status("the reader", reader_status);
    if (publisher_done && publisher_status != 0)
      return describe_status("the publisher", publisher_status);
    return {};
  }
};

// Looks for SIGINT/SIGTERM without waiting; SIGCHLD is dropped (children are reaped by pid).
void take_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGCHLD);
  const timespec now{};
  while (true) {
    const int signal = ::sigtimedwait(&set, nullptr, &now);
    if (signal < 0) return;
    if (signal == SIGINT || signal == SIGTERM) interrupt_seen = true;
  }
}

// Sleeps until `done()` holds for the pair, watching its processes and signals; false (the
// pair stopped, with a reason) on failure or after `patience`.
template <typename Done>
bool watch(Pair& pair, std::atomic<std::uint32_t>& word, Done done,
           std::chrono::nanoseconds patience, const char* what) {
  const std::uint64_t deadline_ns = monotonic_ns() + static_cast<std::uint64_t>(patience.count());
  while (true) {
    const std::uint32_t seen = word.load();
    if (done()) return true;
    take_signals();
    if (interrupt_seen) {
      pair.stop("interrupted");
      return false;
    }
    if (std::string trouble = pair.trouble(); !trouble.empty()) {
      pair.stop(trouble);
      return false;
    }
    if (monotonic_ns() > deadline_ns) {
      pair.stop(fmt::format("{} took more than {} s; its processes were killed", what,
                            std::chrono::duration_cast<std::chrono::seconds>(patience).count()));
      return false;
    }
    futex_wait(word, seen, 100ms);
  }
}

Outcome evaluate(Pair& pair) {
  Outcome outcome;
  outcome.interrupted = interrupt_seen;
  const Run& run = *pair.run;
  Control& control = *pair.control;
  if (!pair.error.empty()) {
    outcome.error = pair.error;
  } else if (control.failed.load() != 0) {
    outcome.error = control.error;
  } else if (pair.reader_status != 0 || pair.publisher_status != 0) {
    outcome.error = pair.reader_status != 0
                        ? describe_status("the reader", pair.reader_status)
                        : describe_status("the publisher", pair.publisher_status);
  } else if (run.measure == Measure::Latency) {
    std::uint64_t cross_cpu = 0;
    for (std::uint64_t k = 0; k < run.count; ++k) {
      const std::uint64_t value = control.latencies_ns()[k];
      outcome.latencies_ns.push_back(value & ~kCrossCpu);
      outcome.cross_cpu.push_back((value & kCrossCpu) != 0);
      cross_cpu += (value & kCrossCpu) != 0;
    }
    std::vector<std::uint64_t> sorted = outcome.latencies_ns;
    std::sort(sorted.begin(), sorted.end());
    outcome.p50_us = percentile_us(sorted, 0.50);
    outcome.p99_us = percentile_us(sorted, 0.99);
    outcome.max_us = static_cast<double>(sorted.back()) / 1000.0;
    outcome.cross_cpu_share = static_cast<double>(cross_cpu) / static_cast<double>(run.count);
    const std::vector<std::uint64_t> sends(control.send_ns(run.count),
                                           control.send_ns(run.count) + run.count);
    outcome.send_p50_ns = static_cast<double>(percentile(sends, 0.50));
    outcome.send_p99_ns = static_cast<double>(percentile(sends, 0.99));
    outcome.ok = true;
  } else {
    outcome.msgs_per_s =
        static_cast<double>(run.count) * 1e9 / static_cast<double>(control.throughput_ns);
    outcome.ok = true;
  }
  return outcome;
}

}  // namespace

std::uint64_t Run::batch_end(std::uint32_t j) const {
  return warmup + std::min(count, (static_cast<std::uint64_t>(j) + 1) * batch);
}

std::string_view name_of(Mode mode) {
  return mode == Mode::Event ? "event" : "poll";
}

std::pair<double, double> timer_cost_ns(std::uint64_t count) {
  std::vector<std::uint64_t> costs(count);
  for (auto& cost : costs) {
    const std::uint64_t before = monotonic_ns();
    cost = monotonic_ns() - before;
  }
  return {static_cast<double>(percentile(costs, 0.50)),
          static_cast<double>(percentile(costs, 0.99))};
}

void Control::fail(std::string_view what) {
  std::uint32_t none = 0;
  if (!failed.compare_exchange_strong(none, 1)) return;
  const std::size_t n = std::min(what.size(), sizeof error - 1);
  std::memcpy(error, what.data(), n);
  error[n] = '\0';
}

Spin::Spin(const Control& control, std::chrono::nanoseconds limit)
    : control_(control), deadline_ns_(monotonic_ns() + static_cast<std::uint64_t>(limit.count())) {}

bool Spin::again() {
  _mm_pause();
  if ((++looks_ & 1023) != 0) return true;
  return control_.failed.load(std::memory_order_relaxed) == 0 && !expired();
}

bool Spin::expired() const {
  return monotonic_ns() >= deadline_ns_;
}

void write_tail(std::byte* payload, std::size_t bytes, std::uint64_t seq) {
  std::memcpy(payload + bytes - sizeof seq, &seq, sizeof seq);
}

void write_head(std::byte* payload, std::uint64_t seq) {
  std::memcpy(payload + 8, &seq, sizeof seq);
  const auto cpu = static_cast<std::uint64_t>(::sched_getcpu());
  std::memcpy(payload + 16, &cpu, sizeof cpu);
  const std::uint64_t stamp = monotonic_ns();
  std::memcpy(payload, &stamp, sizeof stamp);
}

void read_payload(const std::byte* payload, std::size_t bytes, Received& out) {
  std::memcpy(&out.stamp_ns, payload, sizeof out.stamp_ns);
  std::memcpy(&out.seq, payload + 8, sizeof out.seq);
  std::memcpy(&out.tail_seq, payload + bytes - sizeof out.tail_seq, sizeof out.tail_seq);
  out.receive_ns = monotonic_ns();
  std::uint64_t cpu = 0;
  std::memcpy(&cpu, payload + 16, sizeof cpu);
  out.publisher_cpu = static_cast<int>(cpu);
  out.reader_cpu = ::sched_getcpu();  // after the stamp: not part of the latency
}

void block_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGCHLD);
  ::sigprocmask(SIG_BLOCK, &set, &original_mask);
}

void restore_signals() {
  ::sigprocmask(SIG_SETMASK, &original_mask, nullptr);
}

bool interrupted() {
  take_signals();
  return interrupt_seen;
}

std::vector<Outcome> perform(const std::vector<Entry>& entries) {
  std::vector<Pair> pairs(entries.size());
  // Start every row's processes; each sets up (segments, RouDi registration, buffers) and
  // then sleeps until its first turn.
  for (std::size_t k = 0; k < entries.size(); ++k) {
    Pair& pair = pairs[k];
    pair.transport = entries[k].transport;
    pair.run = &entries[k].run;
    const Run& run = *pair.run;
    const std::size_t latency_bytes = run.measure == Measure::Latency ? 2 * run.count * 8 : 0;
    pair.bytes = sizeof(Control) + latency_bytes;
    void* memory =
        ::mmap(nullptr, pair.bytes, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    if (memory == MAP_FAILED) {
      pair.error = fmt::format("cannot map {} bytes: {}", pair.bytes, std::strerror(errno));
      continue;
    }
    pair.control = new (memory) Control{};
    std::memset(pair.control->latencies_ns(), 0, latency_bytes);  // mapped now, not later
    try {
      pair.transport->prepare(run);
    } catch (const std::exception& e) {
      pair.error = e.what();
      continue;
    }
    std::fflush(nullptr);  // or the children flush our buffered output once more
    Control& control = *pair.control;
    Transport& transport = *pair.transport;
    pair.reader = fork_child(control, [&] { read_all(transport, run, control); });
    if (pair.reader > 0)
      pair.publisher = fork_child(control, [&] { publish_all(transport, run, control); });
    pair.transport->forked(run);
    if (pair.reader < 0 || pair.publisher < 0) {
      pair.error = fmt::format("fork failed: {}", std::strerror(errno));
      if (pair.reader > 0) {
        ::kill(pair.reader, SIGKILL);
        ::waitpid(pair.reader, nullptr, 0);
      }
      continue;
    }
    pair.reader_done = pair.publisher_done = false;
  }
  // Nobody measures while another row still sets up (RouDi registration, GiB segments).
  for (Pair& pair : pairs) {
    if (!pair.active()) continue;
    watch(
        pair, pair.control->connected, [&] { return pair.control->connected.load() != 0; },
        kBatchPatience, "setting up");
  }
  std::uint32_t turns = 0;
  for (const Pair& pair : pairs) turns = std::max(turns, pair.run->batches());
  for (std::uint32_t turn = 0; turn < turns; ++turn) {
    for (Pair& pair : pairs) {
      if (!pair.active() || turn >= pair.run->batches()) continue;
      publish_counter(pair.control->go, turn + 1);
      watch(
          pair, pair.control->done, [&] { return pair.control->done.load() >= turn + 1; },
          kBatchPatience, "a turn");
    }
  }
  std::vector<Outcome> outcomes;
  for (Pair& pair : pairs) {
    if (pair.control != nullptr && !pair.reader_done) {
      // After its last turn, a row's processes only close what they opened.
      watch(
          pair, pair.control->done,
          [&] {
            pair.reap();
            return pair.reader_done && pair.publisher_done;
          },
          kPatience, "ending");
    }
    if (pair.reader > 0) pair.transport->ended(pair.reader, WIFSIGNALED(pair.reader_status));
    if (pair.publisher > 0)
      pair.transport->ended(pair.publisher, WIFSIGNALED(pair.publisher_status));
    if (pair.control != nullptr) {
      outcomes.push_back(evaluate(pair));
      ::munmap(pair.control, pair.bytes);
    } else {
      outcomes.emplace_back().error = pair.error;
    }
  }
  return outcomes;
}

}  // namespace tidal::bench
