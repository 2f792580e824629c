#include "services/render/shaders.hpp"

namespace tidal::services::render::shaders {

namespace {
// u(x) in mm at a patient point (mm, LPS): the field texture is trilinear with its border
// repeating, as volume/displaced.hpp samples it.
#define TIDAL_DISPLACEMENT                                                       \
  "uniform sampler3D field;\n"                                                   \
  "uniform mat4 field_from_mm;  // patient mm -> field texture 0..1\n"           \
  "vec3 displacement_mm(vec3 xyz) {\n"                                           \
  "  return textureLod(field, (field_from_mm * vec4(xyz, 1.0)).xyz, 0.0).xyz;\n" \
  "}\n"
}  // namespace

const char* const kFullScreenVertex = R"(#version 450 core
void main() {
  const vec2 corners[3] = vec2[3](vec2(-1.0, -1.0), vec2(3.0, -1.0), vec2(-1.0, 3.0));
  gl_Position = vec4(corners[gl_VertexID], 0.0, 1.0);
}
)";

const char* const kRayCastFragment = "#version 450 core\n" TIDAL_DISPLACEMENT R"(
layout(location = 0) out vec4 colour;
uniform sampler3D ct;            // HU, trilinear
uniform usampler3D labels;       // label ids, fetched at the nearest voxel
uniform usampler3D skip;         // per 8³ block: 1 where no sample in it can read tissue
uniform sampler1D styles;        // per label: colour, opacity of one step
uniform sampler2D needle_depth;  // the needle pass (1: no needle)
uniform sampler2D needle_colour;
uniform mat4 clip_to_mm;         // inverse(projection · view)
uniform mat4 ct_from_mm;         // patient mm -> CT voxel index ijk
uniform vec3 eye_mm;
uniform ivec3 ct_size;
uniform vec2 viewport;
uniform float step_mm;
uniform bool bent;
uniform bool jitter;
uniform uint seed;
uniform float termination;
uniform bool skipping;
uniform bool cut_enabled;
uniform vec3 cut_point;
uniform vec3 cut_normal;
uniform vec3 background;
uniform float window_low;
uniform float window_width;

uint hash32(uint x) {
  x ^= x >> 16; x *= 0x7feb352du; x ^= x >> 15; x *= 0x846ca68bu; x ^= x >> 16;
  return x;
}

vec3 unproject(vec2 ndc, float z) {
  vec4 p = clip_to_mm * vec4(ndc, z, 1.0);
  return p.xyz / p.w;
}

// [enter, exit] in mm along the ray inside the box of voxel centres ± half a voxel.
vec2 box_span(vec3 origin, vec3 step, vec3 low, vec3 high) {
  vec3 a = (low - origin) / step, b = (high - origin) / step;
  vec3 near = min(a, b), far = max(a, b);
  return vec2(max(max(near.x, near.y), max(near.z, 0.0)), min(min(far.x, far.y), far.z));
}

void main() {
  uint x = uint(gl_FragCoord.x), y = uint(viewport.y - gl_FragCoord.y);  // y from the top
  vec2 ndc = 2.0 * gl_FragCoord.xy / viewport - 1.0;
  vec3 direction = normalize(unproject(ndc, -1.0) - eye_mm);
  vec3 origin_ijk = (ct_from_mm * vec4(eye_mm, 1.0)).xyz;
  vec3 step_ijk = mat3(ct_from_mm) * direction;  // ijk per mm
  vec2 span = box_span(origin_ijk, step_ijk, vec3(-0.5), vec3(ct_size) - 0.5);
  vec3 end_colour = background;
  float depth = texelFetch(needle_depth, ivec2(gl_FragCoord.xy), 0).r;
  if (depth < 1.0) {  // the volume ends at the needle's surface
    span.y = min(span.y, distance(unproject(ndc, 2.0 * depth - 1.0), eye_mm));
    end_colour = texelFetch(needle_colour, ivec2(gl_FragCoord.xy), 0).rgb;
  }
  float offset = jitter ? float(hash32(x + hash32(y + hash32(seed))) >> 8) / 16777216.0 : 0.5;
  vec3 gathered = vec3(0.0);
  float opacity = 0.0;
  for (int n = 0; n < 65536; ++n) {
    float t = span.x + (float(n) + offset) * step_mm;
    if (t >= span.y || opacity >= termination) break;
    vec3 ijk = origin_ijk + step_ijk * t;
    if (skipping) {
      ivec3 block = clamp(ivec3(floor((ijk + 0.5) / 8.0)), ivec3(0), textureSize(skip, 0) - 1);
      if (texelFetch(skip, block, 0).r != 0u) {
        // To the first sample beyond this block; the samples stay where the naive ray has them.
        vec3 low = vec3(block * 8) - 0.5;
        float out_mm = box_span(origin_ijk, step_ijk, low, low + 8.0).y;
        n = max(n, int(ceil((out_mm - span.x) / step_mm - offset)) - 1);
        continue;
      }
    }
    vec3 seen = eye_mm + direction * t;
    if (cut_enabled && dot(seen - cut_point, cut_normal) > 0.0) continue;
    vec3 reference = ijk;
    if (bent) reference += mat3(ct_from_mm) * displacement_mm(seen);
    ivec3 voxel = ivec3(floor(reference + 0.5));
    if (any(lessThan(voxel, ivec3(0))) || any(greaterThanEqual(voxel, ct_size))) continue;
    vec4 style = texelFetch(styles, int(texelFetch(labels, voxel, 0).r), 0);
    if (style.a <= 0.0) continue;
    float hu = textureLod(ct, (reference + 0.5) / vec3(ct_size), 0.0).r;
    float shade = 0.35 + 0.65 * clamp((hu - window_low) / window_width, 0.0, 1.0);
    gathered += (1.0 - opacity) * style.a * style.rgb * shade;
    opacity += (1.0 - opacity) * style.a;
  }
  colour = vec4(gathered + (1.0 - opacity) * end_colour, 1.0);
}
)";

const char* const kComposeFragment = R"(#version 450 core
layout(location = 0) out vec4 colour;
uniform sampler2D left;   // or the centre eye
uniform sampler2D right;
uniform int mode;         // StereoMode
uniform ivec2 eye_size;
void main() {
  ivec2 p = ivec2(gl_FragCoord.xy);
  int from_top = eye_size.y - 1 - p.y;
  if (mode == 1) {  // side by side
    colour = p.x < eye_size.x ? texelFetch(left, p, 0) : texelFetch(right, p - ivec2(eye_size.x, 0), 0);
  } else if (mode == 2) {  // top-bottom: GL counts rows from the bottom
    colour = p.y >= eye_size.y ? texelFetch(left, p - ivec2(0, eye_size.y), 0) : texelFetch(right, p, 0);
  } else if (mode == 3) {  // anaglyph: the left eye's grey in red, the right eye in cyan
    vec3 l = texelFetch(left, p, 0).rgb, r = texelFetch(right, p, 0).rgb;
    colour = vec4(dot(l, vec3(0.299, 0.587, 0.114)), r.g, r.b, 1.0);
  } else if (mode == 4) {  // interlaced rows
    colour = (from_top % 2 == 0) ? texelFetch(left, p, 0) : texelFetch(right, p, 0);
  } else {
    colour = texelFetch(left, p, 0);
  }
}
)";

const char* const kOverlayFragment = R"(#version 450 core
layout(location = 0) out vec4 colour;
uniform sampler2D overlay;
uniform ivec2 origin;  // of the overlay's bottom left corner in the picture, pixels
void main() {
  colour = texelFetch(overlay, ivec2(gl_FragCoord.xy) - origin, 0);
}
)";

const char* const kNeedleVertex = R"(#version 450 core
layout(location = 0) in vec3 position_mm;
layout(location = 1) in vec3 normal;
uniform mat4 clip_from_mm;
out vec3 surface_normal;
out vec3 surface_mm;
void main() {
  surface_normal = normal;
  surface_mm = position_mm;
  gl_Position = clip_from_mm * vec4(position_mm, 1.0);
}
)";

const char* const kNeedleFragment = R"(#version 450 core
in vec3 surface_normal;
in vec3 surface_mm;
layout(location = 0) out vec4 colour;
uniform vec3 eye_mm;
uniform vec3 metal;
void main() {
  vec3 to_eye = normalize(eye_mm - surface_mm);
  float facing = length(surface_normal) > 0.0 ? abs(dot(normalize(surface_normal), to_eye)) : 1.0;
  colour = vec4(metal * (0.45 + 0.55 * facing), 1.0);
}
)";

const char* const kProbeCompute = "#version 450 core\n" TIDAL_DISPLACEMENT R"(
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Points { vec4 points_mm[]; };
layout(std430, binding = 1) writeonly buffer Displaced { vec4 displaced_mm[]; };
uniform uint count;
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= count) return;
  vec3 x = points_mm[i].xyz;
  displaced_mm[i] = vec4(x + displacement_mm(x), 1.0);
}
)";

}  // namespace tidal::services::render::shaders
