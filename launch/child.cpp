#include "launch/child.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <map>

extern char** environ;

namespace tidal::launch {

std::vector<std::string> environment_of(const Process& process, const std::string& domain) {
  std::map<std::string, std::string> values;
  for (char** entry = environ; *entry != nullptr; ++entry) {
    const std::string text = *entry;
    const std::size_t equals = text.find('=');
    if (equals != std::string::npos) values[text.substr(0, equals)] = text.substr(equals + 1);
  }
  for (const char* inherited : {"TIDAL_REMAP", "TIDAL_NAMESPACE"}) values.erase(inherited);
  if (!domain.empty()) values["TIDAL_DOMAIN"] = domain;
  std::string remap;
  for (const auto& [from, to] : process.remaps) {
    if (!remap.empty()) remap += ',';
    remap.append(from).append("=").append(to);
  }
  if (!remap.empty()) values["TIDAL_REMAP"] = remap;
  if (!process.name_space.empty()) values["TIDAL_NAMESPACE"] = process.name_space;
  values.insert_or_assign("TIDAL_LINE_BUFFERED",
                          std::string(1, '1'));  // program/output.hpp: by line
  for (const auto& [key, value] : process.env) values[key] = value;
  std::vector<std::string> environment;
  for (const auto& [key, value] : values) environment.push_back(key + "=" + value);
  return environment;
}

namespace {

// In the child between fork and exec: only async-signal-safe calls.
[[noreturn]] void become(const Process& process, pid_t launcher, int output, int input,
                         char* const* argv, char* const* envp) {
  ::setpgid(0, 0);
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (::getppid() != launcher) ::_exit(127);  // the launcher died before the line above
  sigset_t none;
  sigemptyset(&none);
  ::sigprocmask(SIG_SETMASK, &none, nullptr);
  for (int sig = 1; sig < NSIG; ++sig) ::signal(sig, SIG_DFL);  // ignored ones survive exec
  ::dup2(input, STDIN_FILENO);
  ::dup2(output, STDOUT_FILENO);
  ::dup2(output, STDERR_FILENO);
  const char* failed = "cannot enter its working folder";
  if (::chdir(process.cwd.c_str()) == 0) {
    ::execve(process.program.c_str(), argv, envp);
    failed = "cannot be executed";
  }
  const char* why = std::strerror(errno);  // not async-signal-safe in theory; glibc's is
  const char* parts[] = {"tidal launch: ", process.program.c_str(), " ", failed, ": ", why, "\n"};
  for (const char* part : parts) {
    [[maybe_unused]] const ssize_t written = ::write(STDERR_FILENO, part, std::strlen(part));
  }
  ::_exit(127);
}

}  // namespace

ChildProcess start_child(const Process& process, const std::vector<std::string>& environment) {
  std::vector<std::string> words{process.program.string()};
  words.insert(words.end(), process.args.begin(), process.args.end());
  std::vector<char*> argv, envp;
  for (std::string& word : words) argv.push_back(word.data());
  argv.push_back(nullptr);
  std::vector<std::string> env = environment;
  for (std::string& entry : env) envp.push_back(entry.data());
  envp.push_back(nullptr);

  int pipe_fds[2];
  if (::pipe2(pipe_fds, O_CLOEXEC) != 0)
    throw LaunchError(
        fmt::format("{}: cannot make a pipe: {}", process.name, std::strerror(errno)));
  const int input = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  const pid_t launcher = ::getpid();
  const pid_t pid = ::fork();
  if (pid == 0) become(process, launcher, pipe_fds[1], input, argv.data(), envp.data());
  const int fork_error = errno;
  ::close(pipe_fds[1]);
  if (input >= 0) ::close(input);
  if (pid < 0) {
    ::close(pipe_fds[0]);
    throw LaunchError(
        fmt::format("{}: cannot start a process: {}", process.name, std::strerror(fork_error)));
  }
  ::setpgid(pid, pid);  // also here, so that a signal to the group right away finds it
  ::fcntl(pipe_fds[0], F_SETFL, ::fcntl(pipe_fds[0], F_GETFL) | O_NONBLOCK);
  ChildProcess child;
  child.pid = pid;
  child.output = pipe_fds[0];
  child.exit_fd = static_cast<int>(::syscall(SYS_pidfd_open, pid, 0));
  return child;
}

void close_child(ChildProcess& child) {
  if (child.output >= 0) ::close(child.output);
  if (child.exit_fd >= 0) ::close(child.exit_fd);
  child = ChildProcess{};
}

}  // namespace tidal::launch
