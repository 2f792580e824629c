// A real child process for integration tests: started with posix_spawn, its stdout read
// line by line with timeouts, stopped with any signal, its stdin a terminal (a pty) that the
// test types keys into where asked. The destructor kills what is left.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

extern char** environ;

namespace tidal::testing {

class ChildProcess {
 public:
  enum class Stderr { Inherit, IntoStdout };
  enum class Stdin { Inherit, Terminal };
  // Starts `argv[0]` with the current environment (TIDAL_DOMAIN included). Its stderr goes
  // to the test's stderr (so failures show in ctest's output), or is read with its stdout.
  // With Stdin::Terminal its stdin is the far end of a pty, which type() writes to.
  explicit ChildProcess(std::vector<std::string> argv, Stderr stderr_to = Stderr::Inherit,
                        Stdin stdin_from = Stdin::Inherit) {
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC) != 0) throw std::runtime_error("pipe failed");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    if (stdin_from == Stdin::Terminal) {
      terminal_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
      if (terminal_ < 0 || ::grantpt(terminal_) != 0 || ::unlockpt(terminal_) != 0)
        throw std::runtime_error("cannot open a pty");
      posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, ::ptsname(terminal_),
                                       O_RDWR | O_NOCTTY, 0);
    }
    posix_spawn_file_actions_adddup2(&actions, fds[1], STDOUT_FILENO);
    if (stderr_to == Stderr::IntoStdout)
      posix_spawn_file_actions_adddup2(&actions, fds[1], STDERR_FILENO);
    std::vector<char*> args;
    for (auto& a : argv) args.push_back(a.data());
    args.push_back(nullptr);
    int rc = ::posix_spawn(&pid_, args[0], &actions, nullptr, args.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    ::close(fds[1]);
    out_ = fds[0];
    if (rc != 0) throw std::runtime_error("cannot start " + argv[0] + ": " + std::strerror(rc));
  }
  ~ChildProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
    if (out_ >= 0) ::close(out_);
    if (terminal_ >= 0) ::close(terminal_);
  }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }

  // The next line of stdout, or nothing if none came within `timeout` or stdout closed.
  std::optional<std::string> read_line(
      std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (true) {
      if (auto newline = buffer_.find('\n'); newline != std::string::npos) {
        std::string line = buffer_.substr(0, newline);
        buffer_.erase(0, newline + 1);
        return line;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0 || out_ < 0) return std::nullopt;
      pollfd ready{out_, POLLIN, 0};
      if (::poll(&ready, 1, static_cast<int>(left.count())) <= 0) continue;
      char chunk[4096];
      ssize_t n = ::read(out_, chunk, sizeof chunk);
      if (n <= 0) return std::nullopt;
      buffer_.append(chunk, static_cast<std::size_t>(n));
    }
  }
  // Reads lines until one equals `line`; false if stdout ended or the timeout passed first.
  bool wait_for_line(const std::string& line,
                     std::chrono::milliseconds timeout = std::chrono::seconds(20)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (auto got = read_line(std::chrono::duration_cast<std::chrono::milliseconds>(
               deadline - std::chrono::steady_clock::now()))) {
      if (*got == line) return true;
    }
    return false;
  }
  // The value of the next `key=value` line with that key.
  std::optional<std::string> value_of(
      const std::string& key, std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (auto got = read_line(std::chrono::duration_cast<std::chrono::milliseconds>(
               deadline - std::chrono::steady_clock::now()))) {
      if (got->starts_with(key + "=")) return got->substr(key.size() + 1);
    }
    return std::nullopt;
  }

  // Everything it still writes, until it closes its output.
  std::string read_all(std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
    std::string all;
    while (auto line = read_line(timeout)) all += *line + "\n";
    return all + std::exchange(buffer_, {});
  }

  // Stops reading its output, as a reader that exits would (`… | head -1`): its next write
  // there fails with EPIPE (or SIGPIPE).
  void close_output() {
    if (out_ >= 0) ::close(out_);
    out_ = -1;
  }

  // Types `keys` on its terminal (Stdin::Terminal), as a user at the keyboard would.
  void type(const std::string& keys) {
    if (terminal_ < 0 || ::write(terminal_, keys.data(), keys.size()) != ssize_t(keys.size()))
      throw std::runtime_error("cannot type on the child's terminal");
  }

  // Nothing once it has been waited for: kill(-1, sig) would signal every process we may.
  void signal(int sig) {
    if (pid_ > 0) ::kill(pid_, sig);
  }
  // Its exit code (as wait() gives it) if it ends within `timeout`; nothing while it runs on.
  // Once it has ended, the same code again (waitpid(-1) would reap any child of the test).
  std::optional<int> wait_for(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (pid_ > 0) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) return ended(status);
      if (std::chrono::steady_clock::now() >= deadline) return std::nullopt;
      ::usleep(10'000);
    }
    return exit_code_;
  }
  // Waits for the process to end; returns its exit code, or -signal if a signal ended it.
  int wait() {
    int status = 0;
    if (pid_ > 0 && ::waitpid(pid_, &status, 0) == pid_) return ended(status);
    return exit_code_.value_or(-1);
  }

 private:
  int ended(int status) {
    pid_ = -1;
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
    return *exit_code_;
  }

  std::optional<int> exit_code_;
  pid_t pid_ = -1;
  int out_ = -1;
  int terminal_ = -1;  // our end of its stdin's pty
  std::string buffer_;
};

// What a command printed (stdout and stderr together) and how it ended.
struct Result {
  int exit_code;
  std::string output;
};

// Runs a command to its end, as a user would from a shell. One that is still running when
// its output has been silent for `timeout` is killed: exit code -SIGKILL.
inline Result run(std::vector<std::string> argv,
                  std::chrono::milliseconds timeout = std::chrono::seconds(120)) {
  ChildProcess child(std::move(argv), ChildProcess::Stderr::IntoStdout);
  std::string output = child.read_all(timeout);
  if (const std::optional<int> code = child.wait_for(std::chrono::seconds(5)))
    return {*code, output};
  child.signal(SIGKILL);
  return {child.wait(), output + "(killed: it ran on)\n"};
}

#ifdef TIDAL_EXE
// `tidal ARGS...`, the build's own tidal command.
inline Result tidal(std::vector<std::string> args,
                    std::chrono::milliseconds timeout = std::chrono::seconds(120)) {
  args.insert(args.begin(), TIDAL_EXE);
  return run(std::move(args), timeout);
}
#endif

inline bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

}  // namespace tidal::testing
