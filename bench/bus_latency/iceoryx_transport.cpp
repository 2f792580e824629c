// `iceoryx`: Debian's iceoryx 2.0, zero-copy with the untyped publisher (loan, write in place,
// publish) and subscriber (take, read in place, release). Event mode: the reader sleeps in a
// WaitSet until the subscriber has data; poll mode: take() in a loop.
//
// The benchmark starts its own RouDi (iceoryx's broker) with mempools for the payload sizes
// it measures (RouDi's defaults stop at 4 MiB chunks), and stops it at the end with SIGTERM,
// which makes RouDi remove its shared memory; the benchmark checks that it did.
#include <fcntl.h>
#include <fmt/format.h>
#include <pwd.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <unordered_set>

#include "iceoryx_hoofs/log/logmanager.hpp"
#include "iceoryx_posh/popo/untyped_publisher.hpp"
#include "iceoryx_posh/popo/untyped_subscriber.hpp"
#include "iceoryx_posh/popo/wait_set.hpp"
#include "iceoryx_posh/runtime/posh_runtime.hpp"
#include "transports.hpp"

namespace tidal::bench {
namespace {

using namespace std::chrono_literals;

// Chunks of one size that RouDi provides: enough for the messages a run keeps in flight (the
// throughput window, the subscriber queue) plus the ones the publisher and reader hold.
std::uint32_t chunk_count(std::size_t payload_bytes) {
  if (payload_bytes <= 4096) return 512;
  if (payload_bytes <= (2u << 20)) return 8;
  return 4;
}
// Room for the chunk header's alignment padding (payloads are 64-byte aligned).
std::size_t chunk_payload_bytes(std::size_t payload_bytes) {
  return (payload_bytes + 256 + 63) / 64 * 64;
}

std::string find_roudi() {
  if (const char* path = std::getenv("PATH")) {
    std::stringstream folders(path);
    std::string folder;
    while (std::getline(folders, folder, ':')) {
      if (folder.empty()) continue;
      std::string candidate = folder + "/iox-roudi";
      if (::access(candidate.c_str(), X_OK) == 0) return candidate;
    }
  }
  if (::access("/usr/bin/iox-roudi", X_OK) == 0) return "/usr/bin/iox-roudi";
  return {};
}

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// The files RouDi keeps while it runs: its management segment and the data segment, which
// is named after the user.
std::vector<std::string> roudi_shm_files() {
  std::vector<std::string> files = {"/dev/shm/iceoryx_mgmt"};
  if (const passwd* user = ::getpwuid(::geteuid()))
    files.push_back(std::string("/dev/shm/") + user->pw_name);
  return files;
}

// A private RouDi for the benchmark's lifetime.
class Roudi {
 public:
  explicit Roudi(const std::vector<std::size_t>& payload_sizes) {
    const std::string executable = find_roudi();
    if (executable.empty()) {
      problem_ = "iox-roudi is neither in PATH nor in /usr/bin (apt-get install iceoryx)";
      return;
    }
    for (const auto& file : roudi_shm_files()) {
      if (std::filesystem::exists(file)) {
        problem_ = fmt::format(
            "{} exists: another RouDi runs on this machine (one per machine); stop it to get "
            "iceoryx rows",
            file);
        return;
      }
    }
    char dir[] = "/tmp/tidal-bench-roudi.XXXXXX";
    if (::mkdtemp(dir) == nullptr) {
      problem_ = fmt::format("cannot make a folder in /tmp: {}", std::strerror(errno));
      return;
    }
    dir_ = dir;
    const std::string config = dir_ + "/roudi.toml";
    const std::string log = dir_ + "/roudi.log";
    {
      std::ofstream out(config);
      out << "# Written by bus_latency: one mempool per payload size it measures.\n"
             "[general]\nversion = 1\n\n[[segment]]\n";
      std::vector<std::size_t> sizes = payload_sizes;
      std::sort(sizes.begin(), sizes.end());
      for (std::size_t bytes : sizes)
        out << fmt::format("\n[[segment.mempool]]\nsize = {}\ncount = {}\n",
                           chunk_payload_bytes(bytes), chunk_count(bytes));
    }
    std::fflush(nullptr);
    pid_ = ::fork();
    if (pid_ == 0) {
      restore_signals();                   // RouDi must see SIGTERM to clean up
      ::prctl(PR_SET_PDEATHSIG, SIGTERM);  // and see it when the benchmark dies
      const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
      if (fd >= 0) {
        ::dup2(fd, STDOUT_FILENO);
        ::dup2(fd, STDERR_FILENO);
      }
      ::execl(executable.c_str(), "iox-roudi", "-c", config.c_str(), "-l", "warning", nullptr);
      std::fprintf(stderr, "cannot run %s: %s\n", executable.c_str(), std::strerror(errno));
      std::_Exit(127);
    }
    if (pid_ < 0) {
      problem_ = fmt::format("fork: {}", std::strerror(errno));
      return;
    }
    // RouDi reserves (and touches) its whole data segment before it is ready: a few seconds.
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (true) {
      if (read_file(log).find("RouDi is ready for clients") != std::string::npos) return;
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        problem_ = fmt::format("iox-roudi ended before it was ready: {}", read_file(log));
        return;
      }
      if (std::chrono::steady_clock::now() > deadline) {
        problem_ = fmt::format("iox-roudi was not ready after 60 s: {}", read_file(log));
        return;
      }
      std::this_thread::sleep_for(20ms);
    }
  }

  ~Roudi() { stop(); }
  Roudi(const Roudi&) = delete;
  Roudi& operator=(const Roudi&) = delete;

  const std::string& problem() const { return problem_; }

  // Stops RouDi with SIGTERM and checks that it removed its shared memory; returns what went
  // wrong (empty: nothing).
  std::string stop() {
    std::string trouble;
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      int status = 0;
      bool ended = false;
      for (int i = 0; i < 1000 && !ended; ++i) {
        ended = ::waitpid(pid_, &status, WNOHANG) == pid_;
        if (!ended) std::this_thread::sleep_for(10ms);
      }
      if (!ended) {
        trouble += "iox-roudi ignored SIGTERM for 10 s and was killed; ";
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
      }
      pid_ = -1;
      if (ended && !(WIFEXITED(status) && WEXITSTATUS(status) == 0))
        trouble += WIFSIGNALED(status)
                       ? fmt::format("iox-roudi died of signal {}; ", WTERMSIG(status))
                       : fmt::format("iox-roudi exited with status {}; ", WEXITSTATUS(status));
      for (const auto& file : roudi_shm_files()) {
        if (!std::filesystem::exists(file)) continue;
        trouble += fmt::format("RouDi left {} behind (removed now); ", file);
        std::filesystem::remove(file);
      }
    }
    if (!trouble.empty() && !dir_.empty())
      trouble += fmt::format("its log stays in {}/roudi.log", dir_);
    else if (!dir_.empty())
      std::filesystem::remove_all(dir_);
    dir_.clear();
    return trouble;
  }

 private:
  pid_t pid_ = -1;
  std::string dir_;
  std::string problem_;
};

iox::capro::ServiceDescription service_of(const Run& run) {
  return {iox::capro::IdString_t("TidalBench"),
          iox::capro::IdString_t(iox::cxx::TruncateToCapacity, run.name.c_str()),
          iox::capro::IdString_t("payload")};
}

void start_runtime(const char* role) {
  // The client library logs verbosely by default, onto the benchmark's output.
  iox::log::LogManager::GetLogManager().SetDefaultLogLevel(iox::log::LogLevel::kWarn,
                                                           iox::log::LogLevelOutput::kHideLogLevel);
  const std::string name = fmt::format("tidal-bench-{}-{}", role, ::getpid());
  iox::runtime::PoshRuntime::initRuntime(
      iox::RuntimeName_t(iox::cxx::TruncateToCapacity, name.c_str()));
}

class IceoryxSender final : public Sender {
 public:
  explicit IceoryxSender(const Run& run) : bytes_(run.payload_bytes), publisher_(service_of(run)) {}

  bool wait_for_reader(Control& control) override {
    Spin spin(control, kReceiveTimeout);
    while (!publisher_.hasSubscribers()) {
      std::this_thread::sleep_for(1ms);
      if (!spin.again() || spin.expired()) {
        control.fail("iceoryx publisher: no subscriber connected within the timeout");
        return false;
      }
    }
    return true;
  }

  bool send(std::uint64_t seq, bool fill, Control& control) override {
    auto loaned = publisher_.loan(static_cast<std::uint32_t>(bytes_), 64);
    if (loaned.has_error()) {
      control.fail(fmt::format("iceoryx publisher: loan of {} bytes failed (AllocationError {})",
                               bytes_, static_cast<int>(loaned.get_error())));
      return false;
    }
    auto* payload = static_cast<std::byte*>(loaned.value());
    if (fill && filled_.insert(payload).second) std::memset(payload, 0x5a, bytes_);
    write_tail(payload, bytes_, seq);
    write_head(payload, seq);
    publisher_.publish(payload);
    return true;
  }

 private:
  std::size_t bytes_;
  iox::popo::UntypedPublisher publisher_;
  std::unordered_set<const void*> filled_;  // chunks written whole (in warm-up)
};

iox::popo::SubscriberOptions subscriber_options(const Run& run) {
  iox::popo::SubscriberOptions options;
  // Latency runs keep one message in flight; throughput runs up to run.window.
  options.queueCapacity = run.measure == Measure::Latency ? 4 : iox::MAX_SUBSCRIBER_QUEUE_CAPACITY;
  return options;
}

class IceoryxReceiver final : public Receiver {
 public:
  explicit IceoryxReceiver(const Run& run)
      : bytes_(run.payload_bytes),
        mode_(run.mode),
        subscriber_(service_of(run), subscriber_options(run)) {
    const auto deadline = std::chrono::steady_clock::now() + kReceiveTimeout;
    while (subscriber_.getSubscriptionState() != iox::SubscribeState::SUBSCRIBED) {
      if (std::chrono::steady_clock::now() > deadline)
        throw std::runtime_error("iceoryx reader: not subscribed within the timeout");
      std::this_thread::sleep_for(1ms);
    }
    if (mode_ == Mode::Event) {
      waitset_ = std::make_unique<iox::popo::WaitSet<>>();
      if (waitset_->attachState(subscriber_, iox::popo::SubscriberState::HAS_DATA).has_error())
        throw std::runtime_error("iceoryx reader: cannot attach the subscriber to a WaitSet");
    }
  }

  bool receive(Received& out, Control& control) override {
    Spin spin(control, kReceiveTimeout);
    while (true) {
      auto taken = subscriber_.take();
      if (!taken.has_error()) {
        read_payload(static_cast<const std::byte*>(taken.value()), bytes_, out);
        subscriber_.release(taken.value());
        return true;
      }
      if (taken.get_error() != iox::popo::ChunkReceiveResult::NO_CHUNK_AVAILABLE) {
        control.fail("iceoryx reader: take() failed: too many chunks held");
        return false;
      }
      if (mode_ == Mode::Event) {
        waitset_->timedWait(iox::units::Duration::fromSeconds(1));
        if (control.failed.load() != 0) return false;
        if (spin.expired()) break;
      } else if (!spin.again()) {
        if (spin.expired()) break;
        return false;
      }
    }
    control.fail("iceoryx reader: no message within the timeout");
    return false;
  }

 private:
  std::size_t bytes_;
  Mode mode_;
  iox::popo::UntypedSubscriber subscriber_;
  std::unique_ptr<iox::popo::WaitSet<>> waitset_;
};

class IceoryxTransport final : public Transport {
 public:
  explicit IceoryxTransport(const std::vector<std::size_t>& payload_sizes)
      : roudi_(payload_sizes) {}

  std::string_view name() const override { return "iceoryx"; }
  std::string unavailable() const override { return roudi_.problem(); }
  void ended(pid_t /*pid*/, bool killed) override {
    if (killed) last_kill_ = std::chrono::steady_clock::now();
  }
  std::string shutdown() override {
    // RouDi 2.0.3 aborts (and leaves its shared memory) when it is stopped while it still
    // lists a process that is gone: let its monitoring drop killed clients first.
    if (last_kill_) {
      const auto keep_alive =
          std::chrono::milliseconds(iox::runtime::PROCESS_KEEP_ALIVE_TIMEOUT.toMilliseconds());
      std::this_thread::sleep_until(*last_kill_ + keep_alive + 500ms);
    }
    return roudi_.stop();
  }
  std::uint64_t warmup(std::size_t payload_bytes) const override {
    return 2 * chunk_count(payload_bytes) + 2;
  }

  std::unique_ptr<Sender> open_sender(const Run& run) override {
    start_runtime("publisher");
    return std::make_unique<IceoryxSender>(run);
  }
  std::unique_ptr<Receiver> open_receiver(const Run& run) override {
    start_runtime("reader");
    return std::make_unique<IceoryxReceiver>(run);
  }

 private:
  Roudi roudi_;
  std::optional<std::chrono::steady_clock::time_point> last_kill_;
};

}  // namespace

std::unique_ptr<Transport> make_iceoryx_transport(const std::vector<std::size_t>& payload_sizes) {
  return std::make_unique<IceoryxTransport>(payload_sizes);
}

}  // namespace tidal::bench
