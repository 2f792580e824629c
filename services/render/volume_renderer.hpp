// The GPU side of tidal-render: the reference CT and labels as 3D textures, the newest motion
// field uploaded through a pixel buffer, and per eye a fragment shader that casts rays bent by
// the field (x reads the CT at x + u(x)), with early ray termination, empty-space skipping
// (skip_grid.hpp: per block, where the field can make its samples read), jitter, a cut-away plane
// and the needle drawn first so that rays stop at its surface. The eyes are then composed into the
// stereo mode's picture.
//
//   OffscreenContext gl;                               // or a window's context
//   VolumeRenderer renderer(ct, labels, default_transfer());
//   renderer.upload_field(volume::view_of(*field));    // then release the borrowed field
//   PictureTarget target(picture_size(mode, eye_size));
//   renderer.render({left, right}, StereoMode::anaglyph, settings, needle, target.framebuffer());
//   volume::Picture picture = read_picture(target.framebuffer(), target.size());
//
// Needs a current OpenGL 4.5 core context on the calling thread; throws GlError at
// construction if a program does not build. Nothing throws per frame.
#pragma once

#include <array>
#include <glm/glm.hpp>
#include <optional>
#include <span>
#include <vector>

#include "services/render/camera.hpp"
#include "services/render/gl.hpp"
#include "services/render/rays.hpp"
#include "services/render/skip_grid.hpp"
#include "services/render/stereo.hpp"
#include "services/render/transfer.hpp"
#include "volume/displaced.hpp"
#include "volume/picture.hpp"
#include "volume/volume.hpp"

namespace tidal::services::render {

// The needle as seen (patient mm, LPS): a metal cylinder from its hub to its tip.
struct NeedlePose {
  glm::dvec3 tip_mm{0.0};
  glm::dvec3 direction{0.0, 1.0, 0.0};  // unit, hub to tip
  double length_mm = 150;
  double radius_mm = 1.0;
};

// An RGBA8 framebuffer of a picture's size.
class PictureTarget {
 public:
  explicit PictureTarget(glm::ivec2 size);
  GLuint framebuffer() const { return framebuffer_; }
  glm::ivec2 size() const { return size_; }

 private:
  glm::ivec2 size_;
  GlName colour_, framebuffer_;
};

// The pixels of `framebuffer`'s colour buffer (`buffer`: GL_COLOR_ATTACHMENT0 or, for a
// window, GL_BACK), top row first.
volume::Picture read_picture(GLuint framebuffer, glm::ivec2 size,
                             GLenum buffer = GL_COLOR_ATTACHMENT0);

class VolumeRenderer {
 public:
  VolumeRenderer(const volume::Image& ct, const volume::Labels& labels,
                 const TransferFunction& look);

  // New colours and opacities: the styles and the skipping's blocks are rebuilt.
  void set_look(const TransferFunction& look);
  const TransferFunction& look() const { return look_; }
  // Copies the field into a pixel buffer and from there into the field texture, so the
  // caller's borrow can end at once; its grid may differ from the CT's. The blocks bent rays
  // skip are found from it here (skip_grid.hpp: one pass over the field).
  void upload_field(const volume::DisplacementView& field);
  // u = 0 from now on.
  void clear_field();

  // The eyes (one for mono, left and right otherwise) into `target` as `mode` lays them out
  // (quad: target is a window's framebuffer with GL_BACK_LEFT and GL_BACK_RIGHT).
  void render(std::span<const EyeView> eyes, StereoMode mode, const RaySettings& settings,
              const std::optional<NeedlePose>& needle, GLuint target);
  // `picture` (the HUD) over `target` with its top left corner at `top_left` pixels.
  void overlay(const volume::Picture& picture, glm::ivec2 top_left, GLuint target,
               glm::ivec2 target_size);
  // x + u(x) for each point, as the ray-casting shader computes it (the probe test).
  std::vector<glm::dvec3> probe(std::span<const glm::dvec3> points_mm);

 private:
  struct EyeBuffers {
    glm::ivec2 size{0};
    GlName colour, framebuffer;                        // the eye's picture
    GlName needle_colour, needle_depth, needle_frame;  // the needle pass
  };
  void upload_look(float step_mm);
  void upload_blocks(GlName& texture, const std::vector<std::uint8_t>& empty);
  void prepare(EyeBuffers& eye, glm::ivec2 size);
  void draw_needle(const EyeBuffers& buffers, const EyeView& eye, const RaySettings& settings,
                   const std::optional<NeedlePose>& needle);
  void cast(const EyeBuffers& buffers, const EyeView& eye, const RaySettings& settings);
  void compose(StereoMode mode, GLuint target, glm::ivec2 eye_size, int first_eye);

  volume::Geometry ct_grid_;
  volume::Geometry field_grid_;
  volume::Labels labels_;  // a copy: the skip grid is rebuilt from it with each new look
  TransferFunction look_;
  float styles_step_mm_ = -1;  // the step the styles' opacities were computed for
  SkipGrid skip_grid_;
  DisplacementBricks field_bricks_ = displacement_bricks({});
  GlName ct_, labels_texture_, styles_, field_;
  GlName skip_straight_, skip_bent_;  // per block: 1 where straight / bent rays skip it
  struct FieldBuffer {  // a pixel buffer mapped for good, and the upload that reads it
    GlName buffer;
    float* mapped = nullptr;
    std::size_t bytes = 0;
    GLsync fence = nullptr;
    FieldBuffer() = default;
    FieldBuffer(FieldBuffer&& other) noexcept { *this = std::move(other); }
    FieldBuffer& operator=(FieldBuffer&& other) noexcept;
    ~FieldBuffer();
  };
  std::array<FieldBuffer, 2> field_buffers_;  // used in turn
  int next_field_buffer_ = 0;
  GlName ray_program_, compose_program_, overlay_program_, needle_program_, probe_program_;
  GlName empty_vertices_, needle_vertices_, needle_buffer_, overlay_texture_;
  std::array<EyeBuffers, 2> eyes_;
};

}  // namespace tidal::services::render
