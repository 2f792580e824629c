// Text on pictures: fontconfig finds the font, FreeType draws its glyphs.
#include <fmt/format.h>
#include <fontconfig/fontconfig.h>
#include <ft2build.h>
#include FT_FREETYPE_H

#include <algorithm>
#include <cstdio>
#include <mutex>

#include "volume/picture.hpp"

namespace tidal::volume {
namespace {

// The file fontconfig matches for `pattern`, or "" when it knows no font at all.
std::string font_file(const char* pattern) {
  FcConfig* config = FcInitLoadConfigAndFonts();
  if (config == nullptr) return "";
  FcPattern* wanted = FcNameParse(reinterpret_cast<const FcChar8*>(pattern));
  std::string path;
  if (wanted != nullptr) {
    FcConfigSubstitute(config, wanted, FcMatchPattern);
    FcDefaultSubstitute(wanted);
    FcResult result = FcResultNoMatch;
    FcPattern* match = FcFontMatch(config, wanted, &result);
    FcChar8* file = nullptr;
    if (match != nullptr && FcPatternGetString(match, FC_FILE, 0, &file) == FcResultMatch)
      path = reinterpret_cast<const char*>(file);
    if (match != nullptr) FcPatternDestroy(match);
    FcPatternDestroy(wanted);
  }
  FcConfigDestroy(config);
  return path;
}

// The regular and bold faces, loaded once; FreeType faces are not thread-safe, so every use
// holds `mutex`.
class Fonts {
 public:
  Fonts() {
    const std::string regular = font_file("DejaVu Sans");
    const std::string bold = font_file("DejaVu Sans:bold");
    if (!regular.empty() && FT_Init_FreeType(&library_) == 0 &&
        FT_New_Face(library_, regular.c_str(), 0, &regular_) == 0) {
      if (bold.empty() || FT_New_Face(library_, bold.c_str(), 0, &bold_) != 0) bold_ = nullptr;
      return;
    }
    fmt::print(stderr,
               "tidal: warning: no font found (fontconfig matched {}); pictures are drawn "
               "without their text. Install fonts-dejavu-core.\n",
               regular.empty() ? "nothing" : regular);
    regular_ = nullptr;
  }
  ~Fonts() {
    if (library_ != nullptr) FT_Done_FreeType(library_);  // and its faces
  }
  Fonts(const Fonts&) = delete;
  Fonts& operator=(const Fonts&) = delete;

  bool found() const { return regular_ != nullptr; }
  // The face for `style` at its size, or nullptr without a font.
  FT_Face face(const TextStyle& style) {
    FT_Face face = style.bold && bold_ != nullptr ? bold_ : regular_;
    if (face == nullptr) return nullptr;
    FT_Set_Pixel_Sizes(face, 0, static_cast<FT_UInt>(std::max(1, style.size_px)));
    return face;
  }
  std::mutex mutex;

 private:
  FT_Library library_ = nullptr;
  FT_Face regular_ = nullptr, bold_ = nullptr;
};

Fonts& fonts() {
  static Fonts loaded;
  return loaded;
}

// The code points of UTF-8 text; a malformed byte becomes U+FFFD.
std::vector<FcChar32> code_points(std::string_view text) {
  std::vector<FcChar32> points;
  auto* bytes = reinterpret_cast<const FcChar8*>(text.data());
  for (std::size_t at = 0; at < text.size();) {
    FcChar32 point = 0;
    const int used = FcUtf8ToUcs4(bytes + at, &point, static_cast<int>(text.size() - at));
    if (used <= 0) {
      points.push_back(0xFFFD);
      ++at;
    } else {
      points.push_back(point);
      at += static_cast<std::size_t>(used);
    }
  }
  return points;
}

// How far the pen moves over one code point, 26.6 fixed point (no kerning, no shaping: labels
// and numbers need neither).
int advance_of(FT_Face face, FcChar32 point) {
  if (FT_Load_Char(face, point, FT_LOAD_DEFAULT | FT_LOAD_TARGET_LIGHT) != 0) return 0;
  return static_cast<int>(face->glyph->advance.x);
}

void blend(Rgb& pixel, Rgb colour, int coverage) {
  auto mix = [&](std::uint8_t under, std::uint8_t over) {
    return static_cast<std::uint8_t>((under * (255 - coverage) + over * coverage + 127) / 255);
  };
  pixel = {mix(pixel.r, colour.r), mix(pixel.g, colour.g), mix(pixel.b, colour.b)};
}

void blit(Picture& picture, const FT_Bitmap& bitmap, int left, int top, Rgb colour) {
  if (bitmap.pixel_mode != FT_PIXEL_MODE_GRAY) return;
  for (unsigned row = 0; row < bitmap.rows; ++row)
    for (unsigned column = 0; column < bitmap.width; ++column) {
      const int x = left + static_cast<int>(column), y = top + static_cast<int>(row);
      if (x < 0 || y < 0 || x >= picture.width || y >= picture.height) continue;
      const int coverage = bitmap.buffer[row * static_cast<unsigned>(bitmap.pitch) + column];
      if (coverage > 0) blend(picture.at(x, y), colour, coverage);
    }
}

}  // namespace

bool have_font() {
  return fonts().found();
}

int text_width(std::string_view text, const TextStyle& style) {
  Fonts& loaded = fonts();
  std::lock_guard lock(loaded.mutex);
  FT_Face face = loaded.face(style);
  if (face == nullptr) return 0;
  long width = 0;
  for (FcChar32 point : code_points(text)) width += advance_of(face, point);
  return static_cast<int>((width + 32) / 64);
}

void draw_text(Picture& picture, int x, int baseline, std::string_view text,
               const TextStyle& style) {
  Fonts& loaded = fonts();
  std::lock_guard lock(loaded.mutex);
  FT_Face face = loaded.face(style);
  if (face == nullptr) return;
  long pen = 0;  // 26.6 along the baseline
  for (FcChar32 point : code_points(text)) {
    if (style.vertical) {
      FT_Matrix quarter_turn{0, -0x10000, 0x10000, 0};  // FreeType's y points up
      FT_Set_Transform(face, &quarter_turn, nullptr);
    }
    const FT_Error error = FT_Load_Char(face, point, FT_LOAD_RENDER | FT_LOAD_TARGET_LIGHT);
    FT_Set_Transform(face, nullptr, nullptr);
    if (error != 0) continue;
    const FT_GlyphSlot glyph = face->glyph;
    const int along = static_cast<int>((pen + 32) / 64);
    if (style.vertical)
      blit(picture, glyph->bitmap, x + glyph->bitmap_left, baseline - along - glyph->bitmap_top,
           style.colour);
    else
      blit(picture, glyph->bitmap, x + along + glyph->bitmap_left, baseline - glyph->bitmap_top,
           style.colour);
    pen += style.vertical ? glyph->advance.y : glyph->advance.x;
  }
}

std::string fit_text(std::string_view text, int width, const TextStyle& style, bool cut_start) {
  if (text_width(text, style) <= width) return std::string(text);
  const std::string ellipsis = "…";
  std::string kept(text);
  // Drop one code point at a time (never half of one) until it fits.
  auto is_continuation = [](char c) { return (static_cast<unsigned char>(c) & 0xC0) == 0x80; };
  while (!kept.empty()) {
    if (cut_start) {
      std::size_t cut = 1;
      while (cut < kept.size() && is_continuation(kept[cut])) ++cut;
      kept.erase(0, cut);
    } else {
      std::size_t cut = kept.size() - 1;
      while (cut > 0 && is_continuation(kept[cut])) --cut;
      kept.erase(cut);
    }
    const std::string candidate = cut_start ? ellipsis + kept : kept + ellipsis;
    if (text_width(candidate, style) <= width) return candidate;
  }
  return text_width(ellipsis, style) <= width ? ellipsis : "";
}

}  // namespace tidal::volume
