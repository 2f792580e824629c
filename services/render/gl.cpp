#include "services/render/gl.hpp"

#include <epoxy/egl.h>
#include <fmt/format.h>

#include <utility>

namespace tidal::services::render {

namespace {

std::string info_log(GLuint object, bool program) {
  GLint length = 0;
  program ? glGetProgramiv(object, GL_INFO_LOG_LENGTH, &length)
          : glGetShaderiv(object, GL_INFO_LOG_LENGTH, &length);
  std::string log(std::size_t(std::max(length, 1)), '\0');
  program ? glGetProgramInfoLog(object, length, nullptr, log.data())
          : glGetShaderInfoLog(object, length, nullptr, log.data());
  return log.c_str();
}

GLuint compile(GLenum stage, const char* source) {
  const GLuint shader = glCreateShader(stage);
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = 0;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    const std::string log = info_log(shader, false);
    glDeleteShader(shader);
    throw GlError(
        fmt::format("a shader of tidal-render does not compile on {}: {}", describe_gl(), log));
  }
  return shader;
}

}  // namespace

OffscreenContext::OffscreenContext() {
  if (!epoxy_has_egl())
    throw GlError("no EGL library (libEGL.so.1): install libegl1 and libgl1-mesa-dri");
  const auto display =
      eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  EGLint major = 0, minor = 0;
  if (display == EGL_NO_DISPLAY || !eglInitialize(display, &major, &minor))
    throw GlError(
        "EGL has no surfaceless platform (EGL_MESA_platform_surfaceless): install "
        "libegl-mesa0 and libgl1-mesa-dri, or use --window on a display");
  display_ = display;
  eglBindAPI(EGL_OPENGL_API);
  const EGLint attributes[] = {EGL_CONTEXT_MAJOR_VERSION,
                               4,
                               EGL_CONTEXT_MINOR_VERSION,
                               5,
                               EGL_CONTEXT_OPENGL_PROFILE_MASK,
                               EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                               EGL_NONE};
  const auto context = eglCreateContext(display, EGL_NO_CONFIG_KHR, EGL_NO_CONTEXT, attributes);
  if (context == EGL_NO_CONTEXT ||
      !eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
    eglTerminate(display);
    throw GlError(
        fmt::format("EGL {}.{} gives no OpenGL 4.5 core context without a surface "
                    "(error 0x{:x}): tidal-render needs OpenGL 4.5",
                    major, minor, eglGetError()));
  }
  context_ = context;
}

OffscreenContext::~OffscreenContext() {
  eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  eglDestroyContext(display_, context_);
  eglTerminate(display_);
}

std::string describe_gl() {
  const auto text = [](GLenum name) {
    const auto* value = reinterpret_cast<const char*>(glGetString(name));
    return value ? std::string(value) : std::string("?");
  };
  return fmt::format("{}, OpenGL {}", text(GL_RENDERER), text(GL_VERSION));
}

void require_gl_45(const std::string& what_to_do) {
  if (epoxy_gl_version() < 45)
    throw GlError(fmt::format("tidal-render needs OpenGL 4.5 core; this context is {}: {}",
                              describe_gl(), what_to_do));
}

GLuint build_program(const char* vertex, const char* fragment, const char* compute) {
  const GLuint program = glCreateProgram();
  GLuint stages[3] = {0, 0, 0};
  if (vertex) stages[0] = compile(GL_VERTEX_SHADER, vertex);
  if (fragment) stages[1] = compile(GL_FRAGMENT_SHADER, fragment);
  if (compute) stages[2] = compile(GL_COMPUTE_SHADER, compute);
  for (GLuint stage : stages)
    if (stage) glAttachShader(program, stage);
  glLinkProgram(program);
  for (GLuint stage : stages)
    if (stage) glDeleteShader(stage);
  GLint ok = 0;
  glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (!ok) {
    const std::string log = info_log(program, true);
    glDeleteProgram(program);
    throw GlError(
        fmt::format("a program of tidal-render does not link on {}: {}", describe_gl(), log));
  }
  return program;
}

GlName& GlName::operator=(GlName&& other) noexcept {
  if (this != &other) {
    reset();
    name_ = std::exchange(other.name_, 0);
    deleter_ = other.deleter_;
  }
  return *this;
}

void GlName::reset() {
  if (name_ != 0 && deleter_ != nullptr) deleter_(name_);
  name_ = 0;
}

GlName make_texture(GLenum target) {
  GLuint name = 0;
  glCreateTextures(target, 1, &name);
  return {name, [](GLuint n) { glDeleteTextures(1, &n); }};
}
GlName make_buffer() {
  GLuint name = 0;
  glCreateBuffers(1, &name);
  return {name, [](GLuint n) { glDeleteBuffers(1, &n); }};
}
GlName make_framebuffer() {
  GLuint name = 0;
  glCreateFramebuffers(1, &name);
  return {name, [](GLuint n) { glDeleteFramebuffers(1, &n); }};
}
GlName make_vertex_array() {
  GLuint name = 0;
  glCreateVertexArrays(1, &name);
  return {name, [](GLuint n) { glDeleteVertexArrays(1, &n); }};
}
GlName adopt_program(GLuint program) {
  return {program, [](GLuint n) { glDeleteProgram(n); }};
}

}  // namespace tidal::services::render
