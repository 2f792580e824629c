// Looking at the pictures the tools write as a reader would: is the picture of the numbers there
// unchanged, is there a title, a label over it, a colour bar under it, a line naming the input.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "volume/picture.hpp"

namespace tidal::testing {

// Pixels in `box` dark enough to be text on white.
inline int ink(const volume::Picture& picture, volume::Box box) {
  int count = 0;
  for (int y = std::max(box.y, 0); y < std::min(box.y + box.height, picture.height); ++y)
    for (int x = std::max(box.x, 0); x < std::min(box.x + box.width, picture.width); ++x) {
      const volume::Rgb p = picture.at(x, y);
      count += p.r < 160 && p.g < 160 && p.b < 160;
    }
  return count;
}

// Where `panel` appears pixel for pixel in `figure`, its top left corner within the first
// `search` × `search` pixels.
inline std::optional<volume::Box> find_panel(const volume::Picture& figure,
                                             const volume::Picture& panel, int search = 200) {
  for (int top = 0; top <= std::min(search, figure.height - panel.height); ++top)
    for (int left = 0; left <= std::min(search, figure.width - panel.width); ++left) {
      bool same = true;
      for (int y = 0; same && y < panel.height; ++y)
        for (int x = 0; same && x < panel.width; ++x)
          same = figure.at(left + x, top + y) == panel.at(x, y);
      if (same) return volume::Box{left, top, panel.width, panel.height};
    }
  return std::nullopt;
}

// The grey colour bars in the rows from `top` down: runs of an odd number (≥ 101) of pixels
// from black to white, never darker to the right, mid-grey (127) in the middle column, as the
// coronal pictures map their window (volume::grey_of). One box per bar, its rows counted.
inline std::vector<volume::Box> grey_bars(const volume::Picture& figure, int top) {
  std::vector<volume::Box> bars;
  for (int y = std::max(top, 0); y < figure.height; ++y)
    for (int x = 0; x < figure.width; ++x) {
      if (figure.at(x, y) != volume::Rgb{0, 0, 0}) continue;
      int end = x;
      auto grey = [&](int at) {
        const volume::Rgb p = figure.at(at, y);
        return p.r == p.g && p.g == p.b;
      };
      while (end + 1 < figure.width && grey(end + 1) &&
             figure.at(end + 1, y).r >= figure.at(end, y).r)
        ++end;
      const int length = end - x + 1;
      if (length >= 101 && length % 2 == 1 && figure.at(end, y).r == 255 &&
          figure.at(x + length / 2, y).r == 127) {
        auto same = [&](const volume::Box& b) { return b.x == x && b.width == length; };
        auto found = std::find_if(bars.begin(), bars.end(), same);
        if (found == bars.end())
          bars.push_back({x, y, length, 1});
        else
          found->height = y - found->y + 1;
      }
      x = end;
    }
  return bars;
}

// What every figure around `panel` holds: a title above everything, a label just above the
// panel, a key under it, and the line naming the input at the bottom.
inline void expect_explained(const volume::Picture& figure, const volume::Box& panel) {
  EXPECT_GT(ink(figure, {0, 0, figure.width, panel.y - 22}), 150) << "no title";
  EXPECT_GT(ink(figure, {panel.x, panel.y - 20, panel.width, 20}), 30) << "no panel label";
  EXPECT_GT(ink(figure, {0, panel.y + panel.height + 1, figure.width,
                         figure.height - panel.y - panel.height - 30}),
            50)
      << "no key under the panels";
  EXPECT_GT(ink(figure, {0, figure.height - 26, figure.width, 26}), 30) << "no source line";
}

}  // namespace tidal::testing
