#include "spirometer/trace.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <string>
#include <string_view>

namespace tidal::spirometer {

namespace {

std::string_view trim(std::string_view text) {
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t')) text.remove_prefix(1);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t' || text.back() == '\r'))
    text.remove_suffix(1);
  return text;
}

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> cells;
  while (true) {
    const std::size_t comma = line.find(',');
    cells.push_back(trim(line.substr(0, comma)));
    if (comma == std::string_view::npos) return cells;
    line.remove_prefix(comma + 1);
  }
}

}  // namespace

double Trace::duration_s() const {
  const double span = time_s.back() - time_s.front();
  return span + span / double(time_s.size() - 1);
}

double Trace::rate_hz() const {
  return double(time_s.size() - 1) / (time_s.back() - time_s.front());
}

std::size_t Trace::row_at(double t_s) const {
  const double in_loop = std::fmod(std::max(0.0, t_s), duration_s()) + time_s.front();
  const auto after = std::upper_bound(time_s.begin(), time_s.end(), in_loop);
  return after == time_s.begin() ? 0 : std::size_t(after - time_s.begin()) - 1;
}

Trace read_trace(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in)
    throw TraceError(fmt::format("{}: cannot open the trace: check the path", path.string()));
  Trace trace;
  std::string line;
  int line_number = 0;
  bool with_flow = false;
  const auto fail = [&](const std::string& what) {
    throw TraceError(fmt::format("{}:{}: {}", path.string(), line_number, what));
  };
  while (std::getline(in, line)) {
    ++line_number;
    if (trim(line).empty()) continue;
    const std::vector<std::string_view> cells = split(line);
    if (line_number == 1) {
      if (cells.size() < 2 || cells.size() > 3 || cells[0] != "time_s" || cells[1] != "volume_ml" ||
          (cells.size() == 3 && cells[2] != "flow_ml_s"))
        fail(
            fmt::format("the header is \"{}\": write time_s,volume_ml or "
                        "time_s,volume_ml,flow_ml_s",
                        trim(line)));
      with_flow = cells.size() == 3;
      continue;
    }
    if (cells.size() != (with_flow ? 3u : 2u))
      fail(fmt::format("{} values where the header names {}", cells.size(), with_flow ? 3 : 2));
    double values[3] = {};
    for (std::size_t c = 0; c < cells.size(); ++c) {
      const char* end = cells[c].data() + cells[c].size();
      const auto [ptr, error] = std::from_chars(cells[c].data(), end, values[c]);
      if (error != std::errc() || ptr != end || !std::isfinite(values[c]))
        fail(fmt::format("\"{}\" in column {} is not a finite number", cells[c], c + 1));
    }
    if (!trace.time_s.empty() && values[0] <= trace.time_s.back())
      fail(fmt::format("time_s {} does not come after {}: times must increase", values[0],
                       trace.time_s.back()));
    trace.time_s.push_back(values[0]);
    trace.volume_ml.push_back(values[1]);
    if (with_flow) trace.flow_ml_s.push_back(values[2]);
  }
  if (line_number == 0) fail("the trace is empty: write a header time_s,volume_ml and rows");
  if (trace.time_s.size() < 2) fail("the trace needs at least two rows");
  return trace;
}

}  // namespace tidal::spirometer
