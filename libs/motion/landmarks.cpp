#include "motion/landmarks.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <optional>
#include <sstream>

#include "base/percentile.hpp"
#include "volume/sampling.hpp"

namespace tidal::motion {

namespace {

std::vector<std::string> words(const std::string& line) {
  std::vector<std::string> found;
  std::istringstream in(line);
  for (std::string word; in >> word;) found.push_back(word);
  return found;
}

std::optional<double> finite_number(const std::string& word) {
  double value = 0;
  const auto [end, error] = std::from_chars(word.data(), word.data() + word.size(), value);
  if (error != std::errc() || end != word.data() + word.size() || !std::isfinite(value))
    return std::nullopt;
  return value;
}

std::string lowercase(std::string text) {
  std::transform(text.begin(), text.end(), text.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return text;
}

// The point file's lines, numbered from 1, blank ones and comments (#) left out.
std::vector<std::pair<int, std::string>> content_lines(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in)
    throw PointFileError(
        fmt::format("{}: cannot open it; give a landmark file (DIR-Lab: "
                    "\"x y z\" a line; elastix: \"point\" or \"index\", the "
                    "count, the points)",
                    path.string()));
  std::vector<std::pair<int, std::string>> lines;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const std::size_t start = line.find_first_not_of(" \t\r");
    if (start != std::string::npos && line[start] != '#') lines.emplace_back(number, line);
  }
  if (lines.empty())
    throw PointFileError(fmt::format("{}: the file holds no points", path.string()));
  return lines;
}

}  // namespace

PointFile read_points(const std::filesystem::path& path, PointFormat format,
                      const volume::Geometry& grid) {
  const auto lines = content_lines(path);
  auto fail = [&](int line, const std::string& problem) {
    return PointFileError(fmt::format("{}:{}: {}", path.string(), line, problem));
  };
  const std::string first = lowercase(words(lines[0].second)[0]);
  const bool elastix = format == PointFormat::elastix ||
                       (format == PointFormat::automatic && (first == "point" || first == "index"));
  PointFile file{path, "dirlab", {}, {}};
  std::size_t body = 0;  // the first line with a point
  bool voxel_indices = format != PointFormat::millimetres;
  if (!voxel_indices) file.format = "millimetres";
  double index_base = 1;  // DIR-Lab counts voxels from 1, elastix (ITK) from 0
  std::optional<std::size_t> promised;
  if (elastix) {
    if (first != "point" && first != "index")
      throw fail(lines[0].first, fmt::format("'{}' where an elastix point file says \"point\" "
                                             "(mm) or \"index\" (voxels)",
                                             words(lines[0].second)[0]));
    voxel_indices = first == "index";
    index_base = 0;
    file.format = voxel_indices ? "elastix index" : "elastix point";
    const std::vector<std::string> count_words =
        lines.size() > 1 ? words(lines[1].second) : std::vector<std::string>{};
    const std::optional<double> count =
        count_words.size() == 1 ? finite_number(count_words[0]) : std::nullopt;
    if (!count || *count < 0 || *count != std::floor(*count))
      throw fail(lines.size() > 1 ? lines[1].first : lines[0].first + 1,
                 "the second line of an elastix point file is the number of points");
    promised = std::size_t(*count);
    body = 2;
  }
  for (std::size_t n = body; n < lines.size(); ++n) {
    const auto& [number, line] = lines[n];
    const std::vector<std::string> values = words(line);
    std::optional<double> x, y, z;
    if (values.size() == 3)
      x = finite_number(values[0]), y = finite_number(values[1]), z = finite_number(values[2]);
    if (!x || !y || !z)
      throw fail(number,
                 fmt::format("'{}' is not a point: give three numbers x y z{}", line.substr(0, 60),
                             elastix         ? ""
                             : voxel_indices ? " (DIR-Lab voxel indices from 1)"
                                             : " in mm"));
    const glm::dvec3 value(*x, *y, *z);
    file.xyz_mm.push_back(voxel_indices ? grid.to_xyz(value - index_base) : value);
    file.lines.push_back(number);
  }
  if (promised && *promised != file.xyz_mm.size())
    throw fail(lines[1].first, fmt::format("the header promises {} points and {} follow; correct "
                                           "the count or the points",
                                           *promised, file.xyz_mm.size()));
  if (file.xyz_mm.empty())
    throw fail(lines.back().first, "the file holds no points after its header");
  return file;
}

std::string dirlab_points(std::span<const glm::dvec3> xyz_mm, const volume::Geometry& grid) {
  std::string text;
  for (const glm::dvec3& xyz : xyz_mm) {
    const glm::dvec3 ijk = grid.to_ijk(xyz) + 1.0;
    text += fmt::format("{:.4f}\t{:.4f}\t{:.4f}\n", ijk.x, ijk.y, ijk.z);
  }
  return text;
}

std::string elastix_points(std::span<const glm::dvec3> xyz_mm) {
  std::string text = fmt::format("point\n{}\n", xyz_mm.size());
  for (const glm::dvec3& xyz : xyz_mm)
    text += fmt::format("{:.4f} {:.4f} {:.4f}\n", xyz.x, xyz.y, xyz.z);
  return text;
}

TargetRegistrationError target_registration_error(const PointFile& fixed, const PointFile& moving,
                                                  const volume::DisplacementField* u) {
  if (fixed.xyz_mm.size() != moving.xyz_mm.size())
    throw PointFileError(fmt::format(
        "{} holds {} points and {} holds {}; give the two files of one set of landmarks, in "
        "the same order",
        fixed.path.string(), fixed.xyz_mm.size(), moving.path.string(), moving.xyz_mm.size()));
  TargetRegistrationError tre;
  for (std::size_t n = 0; n < fixed.xyz_mm.size(); ++n) {
    glm::dvec3 mapped = fixed.xyz_mm[n];
    if (u) {
      const glm::dvec3 ijk = u->geometry.to_ijk(mapped);
      if (glm::any(glm::lessThan(ijk, glm::dvec3(-0.5))) ||
          glm::any(glm::greaterThan(ijk, glm::dvec3(u->geometry.size) - 0.5)))
        throw PointFileError(fmt::format(
            "{}:{}: the point lies outside the field's grid (at voxel {:.1f}, {:.1f}, {:.1f} of "
            "{}); give the points of the image the field was registered on",
            fixed.path.string(), fixed.lines[n], ijk.x, ijk.y, ijk.z, u->geometry.describe()));
      mapped += glm::dvec3(volume::sample_linear_ijk(*u, ijk));
    }
    tre.per_point_mm.push_back(glm::length(mapped - moving.xyz_mm[n]));
  }
  const std::vector<double>& e = tre.per_point_mm;
  const double count = double(e.size());
  for (double value : e) tre.mean_mm += value / count;
  double squares = 0;
  for (double value : e) squares += (value - tre.mean_mm) * (value - tre.mean_mm);
  tre.sd_mm = e.size() > 1 ? std::sqrt(squares / (count - 1)) : 0.0;
  tre.p95_mm = percentile(e, 0.95);
  tre.max_mm = *std::max_element(e.begin(), e.end());
  return tre;
}

}  // namespace tidal::motion
