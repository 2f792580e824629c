#include "services/render/video.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <vector>

extern char** environ;

namespace tidal::services::render {

namespace {

// How a reaped child ended, for a message.
std::string ending(int status) {
  if (WIFEXITED(status)) return fmt::format("exited with code {}", WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return fmt::format("was killed by signal {}", WTERMSIG(status));
  return "ended";
}

}  // namespace

VideoWriter::VideoWriter(const std::filesystem::path& path, glm::ivec2 size, double fps)
    : path_(path), size_(size) {
  std::vector<std::string> args{"ffmpeg", "-nostdin", "-hide_banner", "-loglevel", "error", "-y",
                                "-f", "rawvideo", "-pixel_format", "rgb24", "-video_size",
                                fmt::format("{}x{}", size.x, size.y), "-framerate",
                                fmt::format("{}", fps), "-i", "pipe:0",
                                // yuv420p (what players expect) needs an even width and height.
                                "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264",
                                "-pix_fmt", "yuv420p", path.string()};
  std::vector<char*> argv;
  for (std::string& arg : args) argv.push_back(arg.data());
  argv.push_back(nullptr);
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) {
    problem_ = fmt::format("no video {}: cannot make a pipe for ffmpeg: {}", path.string(),
                           std::strerror(errno));
    return;
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[0], STDIN_FILENO);
  posix_spawn_file_actions_addclosefrom_np(&actions, STDERR_FILENO + 1);
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  sigset_t defaults, none;
  sigemptyset(&defaults);
  for (const int signal : {SIGPIPE, SIGINT, SIGTERM}) sigaddset(&defaults, signal);
  sigemptyset(&none);
  posix_spawnattr_setsigdefault(&attributes, &defaults);
  posix_spawnattr_setsigmask(&attributes, &none);
  posix_spawnattr_setpgroup(&attributes, 0);  // its own group: our signals are ours to handle
  posix_spawnattr_setflags(&attributes,
                           POSIX_SPAWN_SETPGROUP | POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETSIGMASK);
  const int error = ::posix_spawnp(&pid_, "ffmpeg", &actions, &attributes, argv.data(), environ);
  posix_spawnattr_destroy(&attributes);
  posix_spawn_file_actions_destroy(&actions);
  ::close(fds[0]);
  if (error != 0) {
    ::close(fds[1]);
    pid_ = -1;
    problem_ = error == ENOENT ? fmt::format(
                                     "no video {}: ffmpeg is not on PATH (apt install ffmpeg); the "
                                     "PNG frames are written as ever",
                                     path.string())
                               : fmt::format("no video {}: cannot start ffmpeg: {}", path.string(),
                                             std::strerror(error));
    return;
  }
  pipe_ = fds[1];
}

VideoWriter::~VideoWriter() {
  finish();
}

bool VideoWriter::write(const volume::Picture& picture) {
  if (pipe_ < 0) return false;
  if (picture.width != size_.x || picture.height != size_.y) {
    problem_ = fmt::format("video {}: a frame of {}×{} in a video of {}×{}", path_.string(),
                           picture.width, picture.height, size_.x, size_.y);
    finish();
    return false;
  }
  static_assert(sizeof(volume::Rgb) == 3);
  const auto* bytes = reinterpret_cast<const char*>(picture.pixels.data());
  std::size_t left = picture.pixels.size() * sizeof(volume::Rgb);
  while (left > 0) {
    const ssize_t written = ::write(pipe_, bytes, left);
    if (written < 0 && errno == EINTR) continue;
    if (written <= 0) {  // EPIPE: ffmpeg has gone (SIGPIPE is ignored)
      problem_ =
          fmt::format("video {}: ffmpeg stopped reading after {} frames", path_.string(), frames_);
      finish();
      return false;
    }
    bytes += written;
    left -= std::size_t(written);
  }
  ++frames_;
  return true;
}

bool VideoWriter::finish() {
  if (pipe_ >= 0) ::close(pipe_);  // the end of the stream: ffmpeg writes the file's index
  pipe_ = -1;
  if (pid_ < 0) return problem_.empty();
  int status = 0;
  while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
  }
  pid_ = -1;
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return problem_.empty();
  const std::string how = fmt::format("ffmpeg {} (its message is above)", ending(status));
  problem_ = problem_.empty() ? fmt::format("video {}: {}", path_.string(), how)
                              : fmt::format("{}: {}", problem_, how);
  return false;
}

}  // namespace tidal::services::render
