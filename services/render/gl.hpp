// OpenGL 4.5 core through libepoxy: an offscreen context on EGL's surfaceless platform (no X
// server: Mesa's llvmpipe or a GPU's driver), and the few helpers the renderer needs to build
// programs and textures. A context and everything made in it belong to the thread that made it.
#pragma once

#include <epoxy/gl.h>

#include <string>

#include "base/error.hpp"

namespace tidal::services::render {

struct GlError : Error {
  using Error::Error;
};

// An OpenGL 4.5 core context with no window, current on the calling thread from construction
// to destruction. Throws GlError saying what is missing (EGL, the surfaceless platform, GL 4.5).
class OffscreenContext {
 public:
  OffscreenContext();
  ~OffscreenContext();
  OffscreenContext(const OffscreenContext&) = delete;
  OffscreenContext& operator=(const OffscreenContext&) = delete;

 private:
  void* display_ = nullptr;
  void* context_ = nullptr;
};

// "llvmpipe (LLVM 15.0.6, 256 bits), OpenGL 4.5 (Core Profile) Mesa 22.3.6" of the current one.
std::string describe_gl();
// Throws GlError unless the current context is OpenGL 4.5 or newer.
void require_gl_45(const std::string& what_to_do);

// A linked program of the given stages' sources (nullptr: stage absent); throws GlError with
// the compiler's log.
GLuint build_program(const char* vertex, const char* fragment, const char* compute = nullptr);

// A GL object deleted when its owner goes (textures, buffers, framebuffers, programs).
class GlName {
 public:
  using Deleter = void (*)(GLuint);
  GlName() = default;
  GlName(GLuint name, Deleter deleter) : name_(name), deleter_(deleter) {}
  GlName(GlName&& other) noexcept { *this = std::move(other); }
  GlName& operator=(GlName&& other) noexcept;
  ~GlName() { reset(); }
  void reset();
  GLuint get() const { return name_; }
  operator GLuint() const { return name_; }

 private:
  GLuint name_ = 0;
  Deleter deleter_ = nullptr;
};

GlName make_texture(GLenum target);
GlName make_buffer();
GlName make_framebuffer();
GlName make_vertex_array();
GlName adopt_program(GLuint program);

}  // namespace tidal::services::render
