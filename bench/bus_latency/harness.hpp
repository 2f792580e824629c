// The measuring harness of bus_latency: each row is two processes, a publisher and a reader,
// forked from the benchmark and sharing one control block (handshakes, the reader's
// acknowledgements, its measurements). A transport only says how to send and receive one
// message; pacing, stamps, checks and statistics are the same code for all of them.
//
// The rows of one payload and mode run side by side: all their processes are started first,
// then the benchmark gives each pair in turn a batch of messages (a tenth of its count), round
// after round, while the others sleep. On a shared two-core machine the load changes by the
// second; interleaving lets every transport see the same mix of it.
//
// Payload layout, the same for every transport (tidal puts it in MotionField's trailing array):
//   bytes 0..7    CLOCK_MONOTONIC ns, written by the publisher just before it publishes
//   bytes 8..15   the message's number in the run, from 0
//   bytes 16..23  the CPU the publisher ran on (the reader notes whether it runs on another)
//   last 8 bytes  the message's number again (the reader checks both: a torn or stale
//                 message fails the run)
#pragma once

#include <sys/types.h>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "base/clock.hpp"  // monotonic_ns: the same clock in every process of the machine

namespace tidal::bench {

enum class Mode { Event, Poll };  // the reader sleeps until notified / spins
enum class Measure { Latency, Throughput };

std::string_view name_of(Mode mode);

struct Run {
  std::string name;  // unique within the benchmark; topics and services derive from it
  std::size_t payload_bytes = 0;
  Mode mode = Mode::Event;
  Measure measure = Measure::Latency;
  std::uint64_t warmup = 0;  // messages sent first and not recorded; they write every slot
  std::uint64_t count = 0;   // messages recorded
  std::uint64_t batch = 1;   // recorded messages per turn (the first turn also does the warm-up)
  std::uint64_t window = 1;  // throughput: most messages sent and not yet handled
  std::chrono::nanoseconds gap{0};  // latency: the publisher sleeps this long after each ack

  std::uint64_t total() const { return warmup + count; }
  std::uint32_t batches() const { return static_cast<std::uint32_t>((count + batch - 1) / batch); }
  // Messages [begin, end) of the turn `j`, counting the warm-up.
  std::uint64_t batch_begin(std::uint32_t j) const { return j == 0 ? 0 : warmup + j * batch; }
  std::uint64_t batch_end(std::uint32_t j) const;
};

// Shared by the two processes of a row and the benchmark: an anonymous MAP_SHARED mapping
// made before fork.
struct Control {
  std::atomic<std::uint32_t> publisher_ready;
  std::atomic<std::uint32_t> reader_ready;
  std::atomic<std::uint32_t> connected;  // the publisher sees the reader (set-up finished)
  std::atomic<std::uint32_t> failed;     // first failure wins and writes `error`
  char error[480];
  alignas(64) std::atomic<std::uint32_t> go;       // turns the benchmark granted (futex word)
  std::atomic<std::uint32_t> reader_turn;          // turns the reader has started
  std::atomic<std::uint32_t> done;                 // turns the publisher finished (futex word)
  alignas(64) std::atomic<std::uint64_t> handled;  // messages the reader is done with
  std::atomic<std::uint32_t> acks;  // `handled` as a futex word (throughput: at a turn's end)
  alignas(64) std::uint64_t turn_first_stamp_ns;  // throughput: first recorded of this turn
  std::uint64_t throughput_ns;                    // throughput: sum over turns, first to last
  // Latency: `count` one-way latencies in ns follow this struct (the top bit set: the reader
  // read it on another CPU than the publisher's).
  std::uint64_t* latencies_ns() { return reinterpret_cast<std::uint64_t*>(this + 1); }
  // Latency: then `count` costs in ns of the publisher's send() (loan, head and tail written,
  // publish), timed in the publisher around each call.
  std::uint64_t* send_ns(std::uint64_t count) { return latencies_ns() + count; }

  // Records the first failure of either process (later ones are dropped).
  void fail(std::string_view what);
};

// A spin-wait with a deadline: pause() between looks; gives up when the deadline passes or
// the other process of the run failed.
class Spin {
 public:
  Spin(const Control& control, std::chrono::nanoseconds limit);
  bool again();  // pauses once; false: give up
  bool expired() const;

 private:
  const Control& control_;
  std::uint64_t deadline_ns_;
  std::uint32_t looks_ = 0;
};

// What the reader saw of one message.
struct Received {
  std::uint64_t stamp_ns = 0;    // head: when the publisher published it
  std::uint64_t seq = 0;         // head
  std::uint64_t tail_seq = 0;    // last 8 bytes
  std::uint64_t receive_ns = 0;  // after reading head and tail, before giving it back
  int publisher_cpu = -1;        // head
  int reader_cpu = -1;
};

// Writes the head and tail of a payload; the stamp last, right before publishing.
void write_tail(std::byte* payload, std::size_t bytes, std::uint64_t seq);
void write_head(std::byte* payload, std::uint64_t seq);
// Reads the head and the tail and stamps the receipt (reading them is what "has it" means).
void read_payload(const std::byte* payload, std::size_t bytes, Received& out);

class Sender {
 public:
  virtual ~Sender() = default;
  // Until a reader is connected (iceoryx: subscribed); false on timeout, with the reason
  // in the control block.
  virtual bool wait_for_reader(Control& control) = 0;
  // Publishes message `seq` (write_tail, write_head, publish). With `fill` (warm-up), a slot or
  // chunk it has not written before is first written whole. False on failure, with the reason
  // in the control block.
  virtual bool send(std::uint64_t seq, bool fill, Control& control) = 0;
};

class Receiver {
 public:
  virtual ~Receiver() = default;
  // The next message: the newest one for latency runs, every one in order for throughput
  // runs; sleeps (Mode::Event) or spins (Mode::Poll) until there is one. False on failure
  // or timeout, with the reason in the control block.
  virtual bool receive(Received& out, Control& control) = 0;
};

class Transport {
 public:
  virtual ~Transport() = default;
  virtual std::string_view name() const = 0;
  // Empty when it can run; otherwise why not (shown instead of its rows).
  virtual std::string unavailable() const { return {}; }
  // Messages before recording, so that every slot or chunk it rotates through is written
  // whole once and mapped in both processes.
  virtual std::uint64_t warmup(std::size_t payload_bytes) const = 0;
  // In the benchmark process: before it forks a run's two processes, and right after.
  virtual void prepare(const Run& /*run*/) {}
  virtual void forked(const Run& /*run*/) {}
  // In the benchmark process, for each process of a row once it ended; `killed`: by a signal
  // (the benchmark's SIGKILL, or a crash), so it could not clean up after itself.
  virtual void ended(pid_t /*pid*/, bool /*killed*/) {}
  // Stops what it started for all runs (iceoryx: RouDi). Empty, or what went wrong.
  virtual std::string shutdown() { return {}; }
  // In the run's processes. They throw std::exception when they cannot set up.
  virtual std::unique_ptr<Sender> open_sender(const Run& run) = 0;
  virtual std::unique_ptr<Receiver> open_receiver(const Run& run) = 0;
};

// One row of the table.
struct Result {
  std::string transport;
  std::size_t payload_bytes = 0;
  Mode mode = Mode::Event;
  double p50_us = 0, p99_us = 0, max_us = 0;
  double send_p50_ns = 0, send_p99_ns = 0;  // the publisher's loan + publish
  std::uint64_t samples = 0;
  double cross_cpu_share = 0;  // of messages read on another CPU than the publisher's
  std::optional<double> msgs_per_s;
};

struct Outcome {
  bool ok = false;
  bool interrupted = false;  // SIGINT or SIGTERM arrived while it ran
  std::string error;
  double p50_us = 0, p99_us = 0, max_us = 0;  // latency runs
  double send_p50_ns = 0, send_p99_ns = 0;    // latency runs: the publisher's send()
  double cross_cpu_share = 0;                 // latency runs
  double msgs_per_s = 0;                      // throughput runs
  std::vector<std::uint64_t> latencies_ns;    // latency runs: every one, in order
  std::vector<bool> cross_cpu;                // latency runs: read on another CPU, in order
};

// Blocks SIGINT, SIGTERM and SIGCHLD in the benchmark process: perform() looks for them with
// sigtimedwait. Call first in main, before any thread or child exists.
void block_signals();
// Restores the signal mask of the benchmark's start: every child calls it right after fork.
void restore_signals();
// True once SIGINT or SIGTERM arrived (also when it arrived between runs).
bool interrupted();

// What timing a region costs by itself (two monotonic_ns calls), p50 and p99 in ns over `count`
// tries: the floor under the send() costs.
std::pair<double, double> timer_cost_ns(std::uint64_t count);

// One row: a transport and its run.
struct Entry {
  Transport* transport;
  Run run;
};

// Forks the publisher and reader of every entry, lets them run their batches in turns, and
// evaluates what each reader recorded; outcomes in the order of `entries`. Never throws; a
// failure (of a process, or a timeout) is in that entry's outcome and ends only that entry.
std::vector<Outcome> perform(const std::vector<Entry>& entries);

}  // namespace tidal::bench
