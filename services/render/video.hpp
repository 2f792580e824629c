// The offscreen frames as a video: raw RGB pictures piped into an ffmpeg child process that
// encodes them as H.264 in MP4 (yuv420p, so a picture of odd width or height gets one black
// column or row), no temporary files.
//
//   VideoWriter video(out / "frames.mp4", picture_size, 25);
//   if (!video.recording()) print(video.problem());     // no ffmpeg on PATH, …
//   video.write(picture);                                // each frame, false once ffmpeg is gone
//   if (!video.finish()) print(video.problem());        // ffmpeg has written the file
//
// ffmpeg runs in its own process group, so that a Ctrl-C or the launcher's signal to ours
// reaches only tidal-render, which then ends the video cleanly; if tidal-render dies, ffmpeg
// sees the pipe close and finishes the file with the frames it has. One thread.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <glm/glm.hpp>
#include <string>

#include "volume/picture.hpp"

namespace tidal::services::render {

class VideoWriter {
 public:
  // Starts `ffmpeg` from PATH writing `path` at `fps` frames per second of `size` pixels; when
  // it cannot, recording() is false and problem() says why.
  VideoWriter(const std::filesystem::path& path, glm::ivec2 size, double fps);
  ~VideoWriter();  // finish()
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  bool recording() const { return pipe_ >= 0; }
  // One frame of the size given; false (and no more recording) once ffmpeg has gone.
  bool write(const volume::Picture& picture);
  // Ends the stream and waits for ffmpeg; false, with problem(), if it failed.
  bool finish();
  const std::string& problem() const { return problem_; }
  int frames() const { return frames_; }

 private:
  std::filesystem::path path_;
  glm::ivec2 size_;
  pid_t pid_ = -1;
  int pipe_ = -1;  // ffmpeg's stdin
  int frames_ = 0;
  std::string problem_;
};

}  // namespace tidal::services::render
