// Small volumes for file-format tests: a grid that is neither axis-aligned in memory nor at
// the origin (so swapped axes, lost signs and RAS/LPS mix-ups show), random contents, a
// scratch folder per test, and bit-for-bit comparisons.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <glm/gtc/matrix_transform.hpp>
#include <random>
#include <string>

#include "support/scratch_folder.hpp"
#include "volume/volume.hpp"

namespace tidal::testing {

// A 90° turn about z: i runs along +y, j along -x. Every number is exact in float, so the
// geometry survives even NIfTI's float32 header bit for bit.
inline volume::Geometry turned_grid(glm::ivec3 size = {7, 6, 5}) {
  volume::Geometry g;
  g.size = size;
  g.spacing_mm = {0.75, 1.25, 2.5};
  g.origin_mm = {-120.5, 33.25, 7.0};
  g.direction = glm::dmat3(glm::dvec3(0, 1, 0), glm::dvec3(-1, 0, 0), glm::dvec3(0, 0, 1));
  return g;
}

// A rotation about an oblique axis: no exact float representation.
inline volume::Geometry oblique_grid(glm::ivec3 size = {7, 6, 5}) {
  volume::Geometry g = turned_grid(size);
  g.direction = glm::dmat3(glm::rotate(glm::dmat4(1.0), 0.4, glm::normalize(glm::dvec3(1, 2, 3))));
  g.origin_mm = {-120.37, 33.11, 7.003};
  return g;
}

inline volume::Image random_ct(const volume::Geometry& g, unsigned seed = 1) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<float> hu(-1024.0f, 2000.0f);
  volume::Image ct(g);
  for (float& value : ct.voxels) value = hu(random);
  ct.voxels[0] = -1000.0f;  // the patient package's background value, stored like any other
  return ct;
}

inline volume::Labels random_labels(const volume::Geometry& g, int max_id = 9, unsigned seed = 2) {
  std::mt19937 random(seed);
  std::uniform_int_distribution<int> id(0, max_id);
  volume::Labels labels(g);
  for (auto& value : labels.voxels) value = random() % 3 == 0 ? id(random) : 0;
  return labels;
}

inline volume::DisplacementField random_field(const volume::Geometry& g, unsigned seed = 3) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<float> mm(-12.0f, 12.0f);
  volume::DisplacementField field(g);
  for (auto& u : field.voxels) u = {mm(random), mm(random), mm(random)};
  return field;
}

template <typename T>
bool same_bits(const volume::Volume<T>& a, const volume::Volume<T>& b) {
  return a.voxels.size() == b.voxels.size() &&
         std::memcmp(a.voxels.data(), b.voxels.data(), a.voxels.size() * sizeof(T)) == 0;
}

inline void expect_same_geometry(const volume::Geometry& a, const volume::Geometry& b) {
  EXPECT_EQ(a.size, b.size);
  EXPECT_EQ(a.spacing_mm, b.spacing_mm);
  EXPECT_EQ(a.origin_mm, b.origin_mm);
  for (int c = 0; c < 3; ++c) EXPECT_EQ(a.direction[c], b.direction[c]) << "direction column " << c;
}

inline std::string read_bytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

inline void write_bytes(const std::filesystem::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

// What a test expects of an IoError: its message names the file and contains `words`.
#define EXPECT_IO_ERROR(STATEMENT, FILE_PATH, WORDS)                                        \
  do {                                                                                      \
    try {                                                                                   \
      STATEMENT;                                                                            \
      ADD_FAILURE() << "no IoError from " #STATEMENT;                                       \
    } catch (const ::tidal::volume::IoError& e) {                                           \
      const std::string message = e.what();                                                 \
      EXPECT_NE(message.find(std::filesystem::path(FILE_PATH).string()), std::string::npos) \
          << message;                                                                       \
      EXPECT_NE(message.find(WORDS), std::string::npos) << message;                         \
    }                                                                                       \
  } while (false)

}  // namespace tidal::testing
