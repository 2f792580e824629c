#include "services/render/volume_renderer.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <glm/gtc/type_ptr.hpp>
#include <utility>

#include "services/render/shaders.hpp"

namespace tidal::services::render {

namespace {

GLint at(GLuint program, const char* name) {
  return glGetUniformLocation(program, name);
}

// Patient mm -> continuous voxel index ijk of `g` (the inverse of Geometry::to_xyz).
glm::mat4 ijk_from_mm(const volume::Geometry& g) {
  const glm::dmat3 linear =
      glm::inverse(g.direction * glm::dmat3(glm::scale(glm::dmat4(1.0), g.spacing_mm)));
  glm::dmat4 m(linear);
  m[3] = glm::dvec4(-(linear * g.origin_mm), 1.0);
  return glm::mat4(m);
}

// Patient mm -> texture coordinates 0..1 of `g`: voxel centres at (ijk + 0.5) / size.
glm::mat4 texture_from_mm(const volume::Geometry& g) {
  const glm::dvec3 size(g.size);
  glm::dmat4 to_texture = glm::scale(glm::dmat4(1.0), 1.0 / size);
  to_texture = glm::translate(to_texture, glm::dvec3(0.5));
  return glm::mat4(to_texture * glm::dmat4(ijk_from_mm(g)));
}

void set_sampling(GLuint texture, GLint filter, GLint wrap) {
  glTextureParameteri(texture, GL_TEXTURE_MIN_FILTER, filter);
  glTextureParameteri(texture, GL_TEXTURE_MAG_FILTER, filter);
  for (GLenum axis : {GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R})
    glTextureParameteri(texture, axis, wrap);
}

GlName texture_3d(GLenum format, glm::ivec3 size, GLint filter) {
  GlName texture = make_texture(GL_TEXTURE_3D);
  glTextureStorage3D(texture, 1, format, size.x, size.y, size.z);
  set_sampling(texture, filter, GL_CLAMP_TO_EDGE);
  return texture;
}

GlName texture_2d(GLenum format, glm::ivec2 size) {
  GlName texture = make_texture(GL_TEXTURE_2D);
  glTextureStorage2D(texture, 1, format, size.x, size.y);
  set_sampling(texture, GL_NEAREST, GL_CLAMP_TO_EDGE);
  return texture;
}

// Triangles of the needle's shaft (position, normal per vertex) and its axis as a line, so
// that a needle thinner than a pixel still shows.
std::vector<float> needle_mesh(const NeedlePose& needle, int sides = 16) {
  const glm::dvec3 axis = glm::normalize(needle.direction);
  const glm::dvec3 hub = needle.tip_mm - axis * needle.length_mm;
  const glm::dvec3 any = std::abs(axis.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0);
  const glm::dvec3 u = glm::normalize(glm::cross(axis, any)), v = glm::cross(axis, u);
  std::vector<float> mesh;
  const auto vertex = [&](const glm::dvec3& p, const glm::dvec3& n) {
    mesh.insert(mesh.end(),
                {float(p.x), float(p.y), float(p.z), float(n.x), float(n.y), float(n.z)});
  };
  for (int side = 0; side < sides; ++side) {
    const double a0 = 2 * M_PI * side / sides, a1 = 2 * M_PI * (side + 1) / sides;
    const glm::dvec3 n0 = std::cos(a0) * u + std::sin(a0) * v;
    const glm::dvec3 n1 = std::cos(a1) * u + std::sin(a1) * v;
    const glm::dvec3 h0 = hub + n0 * needle.radius_mm, h1 = hub + n1 * needle.radius_mm;
    const glm::dvec3 t0 = needle.tip_mm + n0 * needle.radius_mm;
    const glm::dvec3 t1 = needle.tip_mm + n1 * needle.radius_mm;
    vertex(h0, n0), vertex(t0, n0), vertex(t1, n1);
    vertex(h0, n0), vertex(t1, n1), vertex(h1, n1);
  }
  vertex(hub, glm::dvec3(0.0)), vertex(needle.tip_mm, glm::dvec3(0.0));  // the axis line
  return mesh;
}

}  // namespace

VolumeRenderer::FieldBuffer& VolumeRenderer::FieldBuffer::operator=(FieldBuffer&& other) noexcept {
  if (this == &other) return *this;
  if (fence != nullptr) glDeleteSync(fence);
  if (mapped != nullptr) glUnmapNamedBuffer(buffer);
  buffer = std::move(other.buffer);
  mapped = std::exchange(other.mapped, nullptr);
  bytes = std::exchange(other.bytes, 0);
  fence = std::exchange(other.fence, nullptr);
  return *this;
}

VolumeRenderer::FieldBuffer::~FieldBuffer() {
  if (fence != nullptr) glDeleteSync(fence);
  if (mapped != nullptr) glUnmapNamedBuffer(buffer);
}

PictureTarget::PictureTarget(glm::ivec2 size)
    : size_(size), colour_(texture_2d(GL_RGBA8, size)), framebuffer_(make_framebuffer()) {
  glNamedFramebufferTexture(framebuffer_, GL_COLOR_ATTACHMENT0, colour_, 0);
}

volume::Picture read_picture(GLuint framebuffer, glm::ivec2 size, GLenum buffer) {
  std::vector<std::uint8_t> rgba(std::size_t(size.x) * size.y * 4);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, framebuffer);
  glReadBuffer(buffer);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, size.x, size.y, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  volume::Picture picture(size.x, size.y);
  for (int y = 0; y < size.y; ++y)
    for (int x = 0; x < size.x; ++x) {
      const std::uint8_t* p =
          &rgba[(std::size_t(size.y - 1 - y) * size.x + x) * 4];  // GL: bottom up
      picture.at(x, y) = {p[0], p[1], p[2]};
    }
  return picture;
}

VolumeRenderer::VolumeRenderer(const volume::Image& ct, const volume::Labels& labels,
                               const TransferFunction& look)
    : ct_grid_(ct.geometry), labels_(labels), look_(look) {
  ray_program_ =
      adopt_program(build_program(shaders::kFullScreenVertex, shaders::kRayCastFragment));
  compose_program_ =
      adopt_program(build_program(shaders::kFullScreenVertex, shaders::kComposeFragment));
  overlay_program_ =
      adopt_program(build_program(shaders::kFullScreenVertex, shaders::kOverlayFragment));
  needle_program_ = adopt_program(build_program(shaders::kNeedleVertex, shaders::kNeedleFragment));
  probe_program_ = adopt_program(build_program(nullptr, nullptr, shaders::kProbeCompute));
  ct_ = texture_3d(GL_R32F, ct.geometry.size, GL_LINEAR);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage3D(ct_, 0, 0, 0, 0, ct.geometry.size.x, ct.geometry.size.y, ct.geometry.size.z,
                      GL_RED, GL_FLOAT, ct.voxels.data());
  std::vector<std::uint8_t> ids(labels.voxels.size());
  std::transform(labels.voxels.begin(), labels.voxels.end(), ids.begin(), [](std::int32_t id) {
    return std::uint8_t(id >= 0 && id < TransferFunction::kLabels ? id : 0);
  });
  labels_texture_ = texture_3d(GL_R8UI, labels.geometry.size, GL_NEAREST);
  glTextureSubImage3D(labels_texture_, 0, 0, 0, 0, labels.geometry.size.x, labels.geometry.size.y,
                      labels.geometry.size.z, GL_RED_INTEGER, GL_UNSIGNED_BYTE, ids.data());
  styles_ = make_texture(GL_TEXTURE_1D);
  glTextureStorage1D(styles_, 1, GL_RGBA32F, TransferFunction::kLabels);
  set_sampling(styles_, GL_NEAREST, GL_CLAMP_TO_EDGE);
  empty_vertices_ = make_vertex_array();
  needle_vertices_ = make_vertex_array();
  needle_buffer_ = make_buffer();
  set_look(look);
  clear_field();
}

void VolumeRenderer::set_look(const TransferFunction& look) {
  look_ = look;
  styles_step_mm_ = -1;
  skip_grid_ = build_skip_grid(labels_, look_);
  upload_blocks(skip_straight_, empty_blocks(skip_grid_, ct_grid_, displacement_bricks({})));
  upload_blocks(skip_bent_, empty_blocks(skip_grid_, ct_grid_, field_bricks_));
}

void VolumeRenderer::upload_blocks(GlName& texture, const std::vector<std::uint8_t>& empty) {
  const glm::ivec3 size = skip_grid_.size;
  if (texture == 0u) texture = texture_3d(GL_R8UI, size, GL_NEAREST);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage3D(texture, 0, 0, 0, 0, size.x, size.y, size.z, GL_RED_INTEGER, GL_UNSIGNED_BYTE,
                      empty.data());
}

void VolumeRenderer::clear_field() {
  field_grid_ = volume::Geometry{};
  field_grid_.size = {1, 1, 1};
  field_ = texture_3d(GL_RGBA32F, field_grid_.size, GL_LINEAR);
  const float zero[4] = {0, 0, 0, 0};
  glTextureSubImage3D(field_, 0, 0, 0, 0, 1, 1, 1, GL_RGBA, GL_FLOAT, zero);
  field_bricks_ = displacement_bricks({});
  upload_blocks(skip_bent_, empty_blocks(skip_grid_, ct_grid_, field_bricks_));
}

void VolumeRenderer::upload_field(const volume::DisplacementView& field) {
  if (field.displacement_mm == nullptr) return clear_field();
  const std::size_t voxels = field.geometry.voxel_count();
  if (field.geometry.size != field_grid_.size)
    field_ = texture_3d(GL_RGBA32F, field.geometry.size, GL_LINEAR);
  field_grid_ = field.geometry;
  FieldBuffer& staging = field_buffers_[std::size_t(next_field_buffer_)];
  next_field_buffer_ = 1 - next_field_buffer_;
  const std::size_t bytes = voxels * 4 * sizeof(float);
  if (staging.bytes != bytes) {
    // Mapped once for good: fresh pages every field cost more than the copy (a 128³ field
    // took 250 ms to write into an orphaned buffer here, page faults in a VM).
    staging = FieldBuffer{};
    staging.buffer = make_buffer();
    const GLbitfield flags = GL_MAP_WRITE_BIT | GL_MAP_PERSISTENT_BIT | GL_MAP_COHERENT_BIT;
    glNamedBufferStorage(staging.buffer, GLsizeiptr(bytes), nullptr, flags);
    staging.mapped =
        static_cast<float*>(glMapNamedBufferRange(staging.buffer, 0, GLsizeiptr(bytes), flags));
    staging.bytes = bytes;
  }
  if (staging.mapped == nullptr) return;
  if (staging.fence != nullptr) {  // the texture upload that last read this buffer is done
    glClientWaitSync(staging.fence, GL_SYNC_FLUSH_COMMANDS_BIT, GLuint64(1'000'000'000));
    glDeleteSync(staging.fence);
    staging.fence = nullptr;
  }
  // Four floats a texel (RGBA32F, a format every driver filters).
  const float* u = field.displacement_mm;
  float* texel = staging.mapped;
  for (std::size_t v = 0; v < voxels; ++v, u += 3, texel += 4)
    texel[0] = u[0], texel[1] = u[1], texel[2] = u[2], texel[3] = 0.0f;
  field_bricks_ = displacement_bricks(field);
  upload_blocks(skip_bent_, empty_blocks(skip_grid_, ct_grid_, field_bricks_));
  glBindBuffer(GL_PIXEL_UNPACK_BUFFER, staging.buffer);
  glTextureSubImage3D(field_, 0, 0, 0, 0, field.geometry.size.x, field.geometry.size.y,
                      field.geometry.size.z, GL_RGBA, GL_FLOAT, nullptr);
  glBindBuffer(GL_PIXEL_UNPACK_BUFFER, 0);
  staging.fence = glFenceSync(GL_SYNC_GPU_COMMANDS_COMPLETE, 0);
}

void VolumeRenderer::upload_look(float step_mm) {
  if (step_mm == styles_step_mm_) return;
  styles_step_mm_ = step_mm;
  std::vector<glm::vec4> styles(TransferFunction::kLabels);
  for (std::int32_t label = 0; label < TransferFunction::kLabels; ++label)
    styles[std::size_t(label)] =
        glm::vec4(look_.at(label).colour, look_.step_opacity(label, step_mm));
  glTextureSubImage1D(styles_, 0, 0, TransferFunction::kLabels, GL_RGBA, GL_FLOAT, styles.data());
}

void VolumeRenderer::prepare(EyeBuffers& eye, glm::ivec2 size) {
  if (eye.size == size) return;
  eye.size = size;
  eye.colour = texture_2d(GL_RGBA8, size);
  eye.framebuffer = make_framebuffer();
  glNamedFramebufferTexture(eye.framebuffer, GL_COLOR_ATTACHMENT0, eye.colour, 0);
  eye.needle_colour = texture_2d(GL_RGBA8, size);
  eye.needle_depth = texture_2d(GL_DEPTH_COMPONENT32F, size);
  eye.needle_frame = make_framebuffer();
  glNamedFramebufferTexture(eye.needle_frame, GL_COLOR_ATTACHMENT0, eye.needle_colour, 0);
  glNamedFramebufferTexture(eye.needle_frame, GL_DEPTH_ATTACHMENT, eye.needle_depth, 0);
}

void VolumeRenderer::draw_needle(const EyeBuffers& buffers, const EyeView& eye,
                                 const RaySettings& settings,
                                 const std::optional<NeedlePose>& needle) {
  glBindFramebuffer(GL_FRAMEBUFFER, buffers.needle_frame);
  glViewport(0, 0, eye.width, eye.height);
  const float background[4] = {settings.background.r, settings.background.g, settings.background.b,
                               1.0f};
  const float far = 1.0f;
  glClearNamedFramebufferfv(buffers.needle_frame, GL_COLOR, 0, background);
  glClearNamedFramebufferfv(buffers.needle_frame, GL_DEPTH, 0, &far);
  if (!needle) return;
  const std::vector<float> mesh = needle_mesh(*needle);
  glNamedBufferData(needle_buffer_, GLsizeiptr(mesh.size() * sizeof(float)), mesh.data(),
                    GL_STREAM_DRAW);
  glVertexArrayVertexBuffer(needle_vertices_, 0, needle_buffer_, 0, 6 * sizeof(float));
  for (GLuint attribute : {0u, 1u}) {
    glEnableVertexArrayAttrib(needle_vertices_, attribute);
    glVertexArrayAttribFormat(needle_vertices_, attribute, 3, GL_FLOAT, GL_FALSE,
                              attribute * 3 * sizeof(float));
    glVertexArrayAttribBinding(needle_vertices_, attribute, 0);
  }
  glUseProgram(needle_program_);
  const glm::mat4 clip_from_mm(eye.projection * eye.view);
  glUniformMatrix4fv(at(needle_program_, "clip_from_mm"), 1, GL_FALSE,
                     glm::value_ptr(clip_from_mm));
  glUniform3fv(at(needle_program_, "eye_mm"), 1, glm::value_ptr(glm::vec3(eye.position_mm)));
  glUniform3f(at(needle_program_, "metal"), 0.78f, 0.80f, 0.84f);
  glEnable(GL_DEPTH_TEST);
  glBindVertexArray(needle_vertices_);
  const GLsizei vertices = GLsizei(mesh.size() / 6);
  glDrawArrays(GL_TRIANGLES, 0, vertices - 2);
  glDrawArrays(GL_LINES, vertices - 2, 2);
  glDisable(GL_DEPTH_TEST);
}

void VolumeRenderer::cast(const EyeBuffers& buffers, const EyeView& eye,
                          const RaySettings& settings) {
  const float step_mm = float(settings.step_for(ct_grid_));
  upload_look(step_mm);
  glBindFramebuffer(GL_FRAMEBUFFER, buffers.framebuffer);
  glViewport(0, 0, eye.width, eye.height);
  const GLuint p = ray_program_;
  glUseProgram(p);
  const GLuint skip = settings.bent ? skip_bent_ : skip_straight_;
  const GLuint textures[] = {
      ct_, labels_texture_, skip, styles_, buffers.needle_depth, buffers.needle_colour, field_};
  const char* names[] = {"ct",           "labels",        "skip", "styles",
                         "needle_depth", "needle_colour", "field"};
  for (int unit = 0; unit < 7; ++unit) {
    glBindTextureUnit(GLuint(unit), textures[unit]);
    glUniform1i(at(p, names[unit]), unit);
  }
  const glm::mat4 clip_to_mm(glm::inverse(eye.projection * eye.view));
  glUniformMatrix4fv(at(p, "clip_to_mm"), 1, GL_FALSE, glm::value_ptr(clip_to_mm));
  glUniformMatrix4fv(at(p, "ct_from_mm"), 1, GL_FALSE, glm::value_ptr(ijk_from_mm(ct_grid_)));
  glUniformMatrix4fv(at(p, "field_from_mm"), 1, GL_FALSE,
                     glm::value_ptr(texture_from_mm(field_grid_)));
  glUniform3fv(at(p, "eye_mm"), 1, glm::value_ptr(glm::vec3(eye.position_mm)));
  glUniform3iv(at(p, "ct_size"), 1, glm::value_ptr(ct_grid_.size));
  glUniform2f(at(p, "viewport"), float(eye.width), float(eye.height));
  glUniform1f(at(p, "step_mm"), step_mm);
  glUniform1i(at(p, "bent"), settings.bent);
  glUniform1i(at(p, "jitter"), settings.jitter);
  glUniform1ui(at(p, "seed"), settings.jitter_seed);
  glUniform1f(at(p, "termination"), settings.termination_opacity);
  glUniform1i(at(p, "skipping"), settings.skipping);
  glUniform1i(at(p, "cut_enabled"), settings.cut.enabled);
  glUniform3fv(at(p, "cut_point"), 1, glm::value_ptr(glm::vec3(settings.cut.point_mm)));
  glUniform3fv(at(p, "cut_normal"), 1, glm::value_ptr(glm::vec3(settings.cut.normal)));
  glUniform3fv(at(p, "background"), 1, glm::value_ptr(settings.background));
  glUniform1f(at(p, "window_low"), look_.window.level_hu - 0.5f * look_.window.width_hu);
  glUniform1f(at(p, "window_width"), look_.window.width_hu);
  glBindVertexArray(empty_vertices_);
  glDrawArrays(GL_TRIANGLES, 0, 3);
}

void VolumeRenderer::compose(StereoMode mode, GLuint target, glm::ivec2 eye_size, int first_eye) {
  const glm::ivec2 size = picture_size(mode, eye_size);
  glBindFramebuffer(GL_FRAMEBUFFER, target);
  glViewport(0, 0, size.x, size.y);
  glUseProgram(compose_program_);
  glBindTextureUnit(0, eyes_[std::size_t(first_eye)].colour);
  glBindTextureUnit(1, eyes_[1].colour);
  glUniform1i(at(compose_program_, "left"), 0);
  glUniform1i(at(compose_program_, "right"), 1);
  glUniform1i(at(compose_program_, "mode"), mode == StereoMode::quad ? 0 : int(mode));
  glUniform2iv(at(compose_program_, "eye_size"), 1, glm::value_ptr(eye_size));
  glBindVertexArray(empty_vertices_);
  glDrawArrays(GL_TRIANGLES, 0, 3);
}

void VolumeRenderer::render(std::span<const EyeView> eyes, StereoMode mode,
                            const RaySettings& settings, const std::optional<NeedlePose>& needle,
                            GLuint target) {
  for (std::size_t e = 0; e < eyes.size() && e < eyes_.size(); ++e) {
    prepare(eyes_[e], {eyes[e].width, eyes[e].height});
    draw_needle(eyes_[e], eyes[e], settings, needle);
    cast(eyes_[e], eyes[e], settings);
  }
  const glm::ivec2 eye_size{eyes[0].width, eyes[0].height};
  if (mode != StereoMode::quad) return compose(mode, target, eye_size, 0);
  for (int e = 0; e < 2; ++e) {  // each eye into its own back buffer
    glBindFramebuffer(GL_FRAMEBUFFER, target);
    glDrawBuffer(e == 0 ? GL_BACK_LEFT : GL_BACK_RIGHT);
    compose(StereoMode::mono, target, eye_size, e);
  }
  glDrawBuffer(GL_BACK);
}

void VolumeRenderer::overlay(const volume::Picture& picture, glm::ivec2 top_left, GLuint target,
                             glm::ivec2 target_size) {
  const glm::ivec2 size{picture.width, picture.height};
  overlay_texture_ = texture_2d(GL_RGB8, size);
  std::vector<volume::Rgb> rows(picture.pixels.size());  // GL: bottom row first
  for (int y = 0; y < size.y; ++y)
    std::copy_n(&picture.pixels[std::size_t(size.y - 1 - y) * size.x], size.x,
                &rows[std::size_t(y) * size.x]);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage2D(overlay_texture_, 0, 0, 0, size.x, size.y, GL_RGB, GL_UNSIGNED_BYTE,
                      rows.data());
  const glm::ivec2 origin{top_left.x, target_size.y - top_left.y - size.y};
  glBindFramebuffer(GL_FRAMEBUFFER, target);
  glViewport(origin.x, origin.y, size.x, size.y);
  glUseProgram(overlay_program_);
  glBindTextureUnit(0, overlay_texture_);
  glUniform1i(at(overlay_program_, "overlay"), 0);
  glUniform2iv(at(overlay_program_, "origin"), 1, glm::value_ptr(origin));
  glBindVertexArray(empty_vertices_);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glViewport(0, 0, target_size.x, target_size.y);
}

std::vector<glm::dvec3> VolumeRenderer::probe(std::span<const glm::dvec3> points_mm) {
  std::vector<glm::vec4> in(points_mm.size());
  for (std::size_t i = 0; i < points_mm.size(); ++i) in[i] = glm::vec4(glm::vec3(points_mm[i]), 1);
  const GlName points = make_buffer(), displaced = make_buffer();
  glNamedBufferData(points, GLsizeiptr(in.size() * sizeof(glm::vec4)), in.data(), GL_STATIC_DRAW);
  glNamedBufferData(displaced, GLsizeiptr(in.size() * sizeof(glm::vec4)), nullptr, GL_STREAM_READ);
  glUseProgram(probe_program_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, points);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, displaced);
  glBindTextureUnit(0, field_);
  glUniform1i(at(probe_program_, "field"), 0);
  glUniformMatrix4fv(at(probe_program_, "field_from_mm"), 1, GL_FALSE,
                     glm::value_ptr(texture_from_mm(field_grid_)));
  glUniform1ui(at(probe_program_, "count"), GLuint(in.size()));
  glDispatchCompute(GLuint((in.size() + 63) / 64), 1, 1);
  glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
  std::vector<glm::vec4> out(in.size());
  glGetNamedBufferSubData(displaced, 0, GLsizeiptr(out.size() * sizeof(glm::vec4)), out.data());
  std::vector<glm::dvec3> result(out.size());
  for (std::size_t i = 0; i < out.size(); ++i) result[i] = glm::dvec3(glm::vec3(out[i]));
  return result;
}

}  // namespace tidal::services::render
