// bus_latency: one-way latency from publish to a reader in another process that has the
// message, for Tidal's bus, iceoryx and a Unix socket pair side by side in one run, event-driven
// and polling, from 64 B to 192 MiB; and messages/s for 64 B. docs/performance.md explains it.
//
//   bus_latency [--json] [--quick] [--transport tidal|iceoryx|uds]...
#include <fmt/format.h>
#include <unistd.h>
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "harness.hpp"
#include "transports.hpp"

namespace tidal::bench {
namespace {

using namespace std::chrono_literals;

constexpr std::size_t kMiB = 1 << 20;

struct Options {
  bool json = false;
  bool quick = false;
  std::vector<std::string> transports;  // empty: all
  std::vector<std::size_t> payloads;    // empty: all
  std::string raw_dir;                  // where every latency run's values go, if anywhere
};

// Messages recorded per latency run, by payload; --quick takes about a sixth.
struct Plan {
  std::size_t payload_bytes;
  std::uint64_t count;
  std::uint64_t quick_count;
};
constexpr Plan kPlans[] = {
    {64, 10000, 2000},
    {1 * kMiB, 2000, 300},
    {24 * kMiB, 300, 40},
    {192 * kMiB, 100, 10},
};
constexpr std::uint64_t kThroughputCount = 200000, kThroughputQuickCount = 20000;
constexpr std::uint64_t kThroughputWindow = 128;
constexpr std::size_t kThroughputPayload = 64;
// The publisher sleeps this long after each acknowledgement: long enough for an event-driven
// reader to be asleep again. The same in poll mode, so that both modes see the same pacing.
constexpr auto kGap = 100us;
// Turns per row: each transport sends a tenth of its messages, then the next one does.
constexpr std::uint64_t kTurns = 10;

constexpr const char* kUsage =
    "usage: bus_latency [--json] [--quick] [--transport NAME]... [--payload BYTES]... [--raw DIR]\n"
    "\n"
    "One-way latency (p50, p99, max in microseconds) from publish to a reader in another\n"
    "process, for payloads of 64 B, 1 MiB, 24 MiB and 192 MiB, with the reader event-driven\n"
    "(asleep until notified) and polling (spinning), and messages/s for 64 B; transports\n"
    "tidal (this project's bus), iceoryx (starts its own iox-roudi) and uds (a Unix socket\n"
    "pair), side by side in one run.\n"
    "\n"
    "  --json             one JSON object per row on stdout, notes on stderr\n"
    "  --quick            fewer messages (the whole run takes well under 30 s)\n"
    "  --transport NAME   only this transport (repeatable): tidal, iceoryx, uds\n"
    "  --payload BYTES    only this payload size (repeatable): 64, 1048576, 25165824, 201326592\n"
    "  --raw DIR          also write each row's latencies (ns, in order; 1: read on another\n"
    "                     CPU than the publisher's) to DIR/<transport>_<bytes>_<mode>_latency.txt\n"
    "  --help             this text\n";

std::string payload_text(std::size_t bytes) {
  if (bytes >= kMiB && bytes % kMiB == 0) return fmt::format("{} MiB", bytes / kMiB);
  return fmt::format("{} B", bytes);
}

std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string one, five, fifteen;
  in >> one >> five >> fifteen;
  return fmt::format("{} {} {}", one, five, fifteen);
}

// Notes go to stdout with the table, to stderr with --json (stdout is then JSON only).
void note(const Options& options, const std::string& text) {
  std::fprintf(options.json ? stderr : stdout, "%s\n", text.c_str());
}

void print_header(const Options& options) {
  if (options.json) return;
  std::printf("%-8s %-8s %-5s %9s %9s %9s %12s %7s %6s %9s %9s\n", "transport", "payload", "mode",
              "p50_us", "p99_us", "max_us", "msgs/s", "samples", "xcpu", "send_p50", "send_p99");
}

void print_row(const Options& options, const Result& row) {
  const std::string rate = row.msgs_per_s ? fmt::format("{:.0f}", *row.msgs_per_s)
                                          : std::string(options.json ? "null" : "-");
  if (options.json) {
    std::printf(
        "{\"transport\":\"%s\",\"payload_bytes\":%zu,\"mode\":\"%s\",\"p50_us\":%.3f,"
        "\"p99_us\":%.3f,\"max_us\":%.3f,\"msgs_per_s\":%s,\"send_p50_ns\":%.0f,"
        "\"send_p99_ns\":%.0f}\n",
        row.transport.c_str(), row.payload_bytes, std::string(name_of(row.mode)).c_str(),
        row.p50_us, row.p99_us, row.max_us, rate.c_str(), row.send_p50_ns, row.send_p99_ns);
  } else {
    std::printf("%-9s %-8s %-5s %9.2f %9.2f %9.2f %12s %7llu %5.0f%% %9.0f %9.0f\n",
                row.transport.c_str(), payload_text(row.payload_bytes).c_str(),
                std::string(name_of(row.mode)).c_str(), row.p50_us, row.p99_us, row.max_us,
                rate.c_str(), static_cast<unsigned long long>(row.samples),
                100 * row.cross_cpu_share, row.send_p50_ns, row.send_p99_ns);
  }
  std::fflush(stdout);
}

// Segments of our private domain that are still there (none should be).
std::vector<std::filesystem::path> leftover_segments(const std::string& domain) {
  std::vector<std::filesystem::path> files;
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator("/dev/shm", error))
    if (entry.path().filename().string().starts_with("tidal." + domain + "."))
      files.push_back(entry.path());
  return files;
}

void write_raw(const std::string& dir, const std::string& name, const Outcome& outcome) {
  std::filesystem::create_directories(dir);
  std::ofstream out(dir + "/" + name + ".txt");
  out << "# latency_ns cross_cpu\n";
  for (std::size_t k = 0; k < outcome.latencies_ns.size(); ++k)
    out << outcome.latencies_ns[k] << ' ' << (outcome.cross_cpu[k] ? 1 : 0) << '\n';
}

// What the numbers mean, above the table (docs/performance.md says more).
void describe_method(const Options& options, const std::string& domain) {
  const std::string lines[] = {
      fmt::format("bus_latency{}: one-way latency, publish -> a reader in another process has it",
                  options.quick ? " --quick" : ""),
      fmt::format("  {} CPUs, load average {}; no CPU pinning, SCHED_OTHER; TIDAL_DOMAIN={}",
                  ::sysconf(_SC_NPROCESSORS_ONLN), load_average(), domain),
      "  stamp: CLOCK_MONOTONIC written into the payload just before publish; the reader stamps",
      "    again after reading the payload's first and last 8 bytes (first and last cache line)",
      "  zero copy (tidal, iceoryx): a message writes only its stamp and number, at its head and",
      "    tail; warm-up messages (not recorded) wrote every slot or chunk whole once",
      "  uds: a SOCK_STREAM socket pair; every byte is copied through the kernel, every message",
      "  event: the reader sleeps until notified (tidal wait(), iceoryx WaitSet, blocking read);",
      "    poll: the reader spins (tidal latest(), iceoryx take(), non-blocking read)",
      fmt::format(
          "  one message in flight: the publisher sleeps until the reader's ack, then {} us",
          std::chrono::microseconds(kGap).count()),
      "  xcpu: messages read on another CPU than the publisher's; on this kind of VM a reader",
      "    woken on the other, idle CPU waits tens of us for that CPU to wake",
      "  the transports of one payload and mode take turns, a tenth of their messages at a time",
      fmt::format("  msgs/s (64 B): the publisher at most {} messages ahead, all received in order",
                  kThroughputWindow),
      fmt::format("  tidal carries a MotionField: the payload in displacement_mm, {} B of fields "
                  "before it",
                  tidal_fixed_bytes()),
  };
  for (const std::string& line : lines) note(options, line);
}

bool wanted(const Options& options, std::string_view transport) {
  return options.transports.empty() ||
         std::find(options.transports.begin(), options.transports.end(), transport) !=
             options.transports.end();
}

int run_benchmark(const Options& options) {
  // Our own domain: we see no one's topics and no one sees ours.
  const std::string domain = fmt::format("bench-{}", ::getpid());
  ::setenv("TIDAL_DOMAIN", domain.c_str(), 1);

  std::vector<std::size_t> payloads;
  for (const Plan& plan : kPlans) payloads.push_back(plan.payload_bytes);

  std::vector<std::unique_ptr<Transport>> transports;
  if (wanted(options, "tidal")) transports.push_back(make_tidal_transport());
  if (wanted(options, "iceoryx")) {
#ifdef TIDAL_BENCH_ICEORYX
    auto iceoryx = make_iceoryx_transport(payloads);
    if (std::string why = iceoryx->unavailable(); !why.empty())
      note(options, fmt::format("no iceoryx rows: {}", why));
    else
      transports.push_back(std::move(iceoryx));
#else
    note(options,
         "no iceoryx rows: this bus_latency was built without iceoryx (find_package(iceoryx_posh) "
         "found nothing at configure time; apt-get install libiceoryx-posh-dev and reconfigure)");
#endif
  }
  if (wanted(options, "uds")) transports.push_back(make_uds_transport());

  describe_method(options, domain);
  const auto [timer_p50, timer_p99] = timer_cost_ns(100000);
  note(options, fmt::format("send_p50/p99: ns the publisher's send() takes (loan or buffer, 16 B "
                            "of head and tail written, publish; the futex wake of a sleeping "
                            "reader in event mode), timed around each call; timing an empty "
                            "region costs p50 {:.0f} / p99 {:.0f} ns",
                            timer_p50, timer_p99));
  print_header(options);

  int failures = 0;
  for (const Plan& plan : kPlans) {
    if (!options.payloads.empty() && std::find(options.payloads.begin(), options.payloads.end(),
                                               plan.payload_bytes) == options.payloads.end())
      continue;
    for (Mode mode : {Mode::Event, Mode::Poll}) {
      if (interrupted()) break;
      // The transports of one payload and mode run side by side, in turns of a tenth.
      std::vector<Entry> latency_runs, throughput_runs;
      for (auto& transport : transports) {
        Run run;
        run.payload_bytes = plan.payload_bytes;
        run.mode = mode;
        run.count = options.quick ? plan.quick_count : plan.count;
        run.batch = (run.count + kTurns - 1) / kTurns;
        run.warmup = transport->warmup(plan.payload_bytes);
        run.gap = kGap;
        run.name =
            fmt::format("{}_{}_{}_latency", transport->name(), plan.payload_bytes, name_of(mode));
        latency_runs.push_back({transport.get(), run});
        if (plan.payload_bytes != kThroughputPayload) continue;
        run.measure = Measure::Throughput;
        run.count = options.quick ? kThroughputQuickCount : kThroughputCount;
        run.batch = (run.count + kTurns - 1) / kTurns;
        run.window = kThroughputWindow;
        run.name = fmt::format("{}_{}_{}_throughput", transport->name(), plan.payload_bytes,
                               name_of(mode));
        throughput_runs.push_back({transport.get(), run});
      }
      const std::vector<Outcome> latencies = perform(latency_runs);
      const std::vector<Outcome> throughputs = throughput_runs.empty() || interrupted()
                                                   ? std::vector<Outcome>{}
                                                   : perform(throughput_runs);
      if (interrupted()) break;
      for (std::size_t k = 0; k < latency_runs.size(); ++k) {
        const Run& run = latency_runs[k].run;
        const Outcome& latency = latencies[k];
        std::string error = latency.error;
        if (error.empty() && !throughput_runs.empty() && !throughputs[k].ok)
          error = "msgs/s: " + throughputs[k].error;
        if (!error.empty()) {
          std::fprintf(stderr, "bus_latency: %s %s %s failed: %s\n",
                       std::string(latency_runs[k].transport->name()).c_str(),
                       payload_text(plan.payload_bytes).c_str(), std::string(name_of(mode)).c_str(),
                       error.c_str());
          ++failures;
          continue;
        }
        if (!options.raw_dir.empty()) write_raw(options.raw_dir, run.name, latency);
        Result row;
        row.transport = latency_runs[k].transport->name();
        row.payload_bytes = plan.payload_bytes;
        row.mode = mode;
        row.p50_us = latency.p50_us;
        row.p99_us = latency.p99_us;
        row.max_us = latency.max_us;
        row.send_p50_ns = latency.send_p50_ns;
        row.send_p99_ns = latency.send_p99_ns;
        row.samples = run.count;
        row.cross_cpu_share = latency.cross_cpu_share;
        if (!throughput_runs.empty()) row.msgs_per_s = throughputs[k].msgs_per_s;
        print_row(options, row);
      }
    }
  }
  const bool stopped = interrupted();
  for (auto& transport : transports) {
    if (std::string trouble = transport->shutdown(); !trouble.empty()) {
      std::fprintf(stderr, "bus_latency: %s: %s\n", std::string(transport->name()).c_str(),
                   trouble.c_str());
      ++failures;
    } else if (transport->name() == "iceoryx") {
      note(options, "iox-roudi stopped with SIGTERM; it left nothing in /dev/shm");
    }
  }
  transports.clear();

  for (const auto& file : leftover_segments(domain)) {
    std::fprintf(stderr, "bus_latency: %s was left behind; removing it\n", file.c_str());
    std::filesystem::remove(file);
    ++failures;
  }
  if (stopped) {
    std::fprintf(stderr, "bus_latency: interrupted\n");
    return 130;
  }
  note(options, fmt::format("load average at the end: {}", load_average()));
  return failures == 0 ? 0 : 1;
}

}  // namespace
}  // namespace tidal::bench

int main(int argc, char** argv) {
  using tidal::bench::kUsage;
  tidal::bench::Options options;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--json") {
      options.json = true;
    } else if (arg == "--quick") {
      options.quick = true;
    } else if (arg == "--transport" && i + 1 < argc) {
      const std::string name = argv[++i];
      if (name != "tidal" && name != "iceoryx" && name != "uds") {
        std::fprintf(stderr, "bus_latency: unknown transport '%s' (tidal, iceoryx, uds)\n%s",
                     name.c_str(), kUsage);
        return 2;
      }
      options.transports.push_back(name);
    } else if (arg == "--payload" && i + 1 < argc) {
      const std::string bytes = argv[++i];
      const auto known = std::find_if(
          std::begin(tidal::bench::kPlans), std::end(tidal::bench::kPlans),
          [&](const auto& plan) { return std::to_string(plan.payload_bytes) == bytes; });
      if (known == std::end(tidal::bench::kPlans)) {
        std::fprintf(stderr,
                     "bus_latency: no payload of %s bytes (64, 1048576, 25165824, 201326592)\n%s",
                     bytes.c_str(), kUsage);
        return 2;
      }
      options.payloads.push_back(known->payload_bytes);
    } else if (arg == "--raw" && i + 1 < argc) {
      options.raw_dir = argv[++i];
    } else if (arg == "--help" || arg == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else {
      std::fprintf(stderr, "bus_latency: unknown argument '%s'\n%s", arg.c_str(), kUsage);
      return 2;
    }
  }
  tidal::bench::block_signals();  // before any child exists
  return tidal::bench::run_benchmark(options);
}
