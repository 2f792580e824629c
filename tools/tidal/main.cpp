// tidal: the one command of the Tidal training station. Verbs are in the files beside this.
#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>
#include <algorithm>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <string>
#include <utility>
#include <vector>

#include "cli.hpp"
#include "program/output.hpp"

namespace tidal::cli {

std::atomic<bool> interrupted{false};

namespace {
std::vector<std::pair<std::string, void (*)(CLI::App&)>>& verbs() {
  static std::vector<std::pair<std::string, void (*)(CLI::App&)>> all;
  return all;
}
}  // namespace

Verb::Verb(const char* name, void (*add)(CLI::App&)) {
  verbs().emplace_back(name, add);
}

void add_registered_verbs(CLI::App& app) {
  std::sort(verbs().begin(), verbs().end());
  for (const auto& [name, add] : verbs()) add(app);
}

namespace {
// Written by the signal handler, so that a sleep wakes whichever thread the signal went to
// (libraries start threads of their own).
int interrupt_fd = -1;

void on_stop_signal(int) {
  interrupted = true;
  const std::uint64_t one = 1;
  [[maybe_unused]] const ssize_t written = ::write(interrupt_fd, &one, sizeof one);
}
}  // namespace

bool sleep_unless_interrupted(std::chrono::steady_clock::time_point until, int input) {
  while (!interrupted) {
    const auto left = until - std::chrono::steady_clock::now();
    if (left <= std::chrono::steady_clock::duration::zero()) break;
    const auto seconds = std::chrono::floor<std::chrono::seconds>(left);
    const timespec wait{seconds.count(), long((left - seconds) / std::chrono::nanoseconds(1))};
    pollfd wake[2] = {{interrupt_fd, POLLIN, 0}, {input, POLLIN, 0}};
    // (std::this_thread::sleep_until sleeps on through a signal)
    if (::ppoll(wake, input >= 0 ? 2 : 1, &wait, nullptr) > 0 && wake[1].revents != 0) break;
  }
  return !interrupted;
}

namespace {

// What a parse left over, such as a verb that does not exist: `tidal UNKNOWN --help` must say
// so rather than print the help of the level above.
std::string leftover(const CLI::App& app) {
  const std::vector<std::string> extras = app.remaining(true);
  return extras.empty() ? std::string{} : extras.front();
}

}  // namespace
}  // namespace tidal::cli

int main(int argc, char** argv) {
  using namespace tidal::cli;
  tidal::program::survive_lost_readers();  // `tidal … | head -1` must not kill long work
  CLI::App app{"Tidal: VR needle-puncture training on a breathing virtual patient", "tidal"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "tidal " TIDAL_VERSION);
  add_registered_verbs(app);

  // A write past `ulimit -f` then fails with EFBIG, which the writer reports (and cleans up
  // after), instead of killing the command half way.
  std::signal(SIGXFSZ, SIG_IGN);
  interrupt_fd = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    if (const std::string unknown = leftover(app); !unknown.empty()) {
      std::fprintf(stderr,
                   "tidal: '%s' is not a verb or argument here; `tidal --help` lists them\n",
                   unknown.c_str());
      return 2;
    }
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  } catch (const BadUsage& e) {
    std::fprintf(stderr, "tidal: %s\n", e.what());
    return 2;
  } catch (const Failure& e) {
    std::fprintf(stderr, "tidal: %s\n", e.what());
    return 1;
  } catch (
      const std::exception& e) {  // bus::Error, volume::IoError, …: their messages say what to do
    std::fprintf(stderr, "tidal: %s\n", e.what());
    return 1;
  }
  return 0;
}
