#include "motion/surrogate_table.hpp"

#include <fmt/format.h>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <optional>

namespace tidal::motion {

namespace {

std::string trim(std::string_view text) {
  const auto first = text.find_first_not_of(" \t\r");
  if (first == std::string_view::npos) return {};
  const auto last = text.find_last_not_of(" \t\r");
  return std::string(text.substr(first, last - first + 1));
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> cells;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    cells.push_back(trim(std::string_view(line).substr(start, comma - start)));
    if (comma == std::string::npos) return cells;
    start = comma + 1;
  }
}

}  // namespace

std::vector<BreathingState> SurrogateTable::states() const {
  std::vector<BreathingState> result;
  for (const SurrogatePhase& row : phases) result.push_back(row.state);
  return result;
}

SurrogateTable read_surrogate_table(const std::filesystem::path& csv) {
  std::ifstream in(csv);
  if (!in)
    throw SurrogateTableError(
        fmt::format("{}: cannot open it; give the surrogate.csv that "
                    "`tidal phantom` wrote, or one with the columns phase, "
                    "time_s, volume_ml, flow_ml_s, reference",
                    csv.string()));
  auto fail = [&](int line, const std::string& problem) {
    return SurrogateTableError(fmt::format("{}:{}: {}", csv.string(), line, problem));
  };
  std::string line;
  if (!std::getline(in, line)) throw fail(1, "the file is empty; the first row names the columns");
  const std::vector<std::string> header = split(line);
  auto column = [&](const char* name) -> std::optional<std::size_t> {
    const auto found = std::find(header.begin(), header.end(), name);
    if (found == header.end()) return std::nullopt;
    return std::size_t(found - header.begin());
  };
  const auto phase_column = column("phase"), time_column = column("time_s"),
             volume_column = column("volume_ml"), flow_column = column("flow_ml_s"),
             reference_column = column("reference");
  for (auto [name, found] :
       {std::pair{"phase", phase_column}, std::pair{"volume_ml", volume_column},
        std::pair{"flow_ml_s", flow_column}})
    if (!found)
      throw fail(1, fmt::format("no column '{}' in the header '{}'; the columns are phase, "
                                "time_s, volume_ml, flow_ml_s, reference",
                                name, line));

  SurrogateTable table;
  std::vector<int> reference_lines;
  std::vector<int> line_of_row;
  for (int number = 2; std::getline(in, line); ++number) {
    if (trim(line).empty()) continue;
    const std::vector<std::string> cells = split(line);
    auto number_in = [&](std::size_t col, const char* name) {
      if (col >= cells.size())
        throw fail(number, fmt::format("the row has {} values, so no '{}'", cells.size(), name));
      const std::string& cell = cells[col];
      double value = 0;
      const auto [end, error] = std::from_chars(cell.data(), cell.data() + cell.size(), value);
      if (error != std::errc() || end != cell.data() + cell.size() || !std::isfinite(value))
        throw fail(number, fmt::format("{} '{}' is not a finite number", name, cell));
      return value;
    };
    SurrogatePhase row;
    const double phase = number_in(*phase_column, "phase");
    if (phase != std::floor(phase) || phase < 0 || phase > 1e6)
      throw fail(number, fmt::format("phase '{}' is not a phase number (0, 1, 2, …)", phase));
    row.phase = int(phase);
    if (time_column) row.time_s = number_in(*time_column, "time_s");
    row.state = {number_in(*volume_column, "volume_ml"), number_in(*flow_column, "flow_ml_s")};
    if (reference_column && *reference_column < cells.size()) {
      const std::string& flag = cells[*reference_column];
      if (flag == "1" || flag == "true" || flag == "yes")
        reference_lines.push_back(number), table.reference_phase = row.phase;
      else if (!(flag.empty() || flag == "0" || flag == "false" || flag == "no"))
        throw fail(number, fmt::format("reference '{}' is neither 1 nor 0", flag));
    }
    table.phases.push_back(row);
    line_of_row.push_back(number);
  }
  if (table.phases.empty()) throw fail(2, "no phases below the header");
  if (reference_lines.size() > 1)
    throw fail(reference_lines[1], fmt::format("a second reference phase (the first is on line "
                                               "{}); flag exactly one phase",
                                               reference_lines[0]));
  std::vector<std::size_t> order(table.phases.size());
  for (std::size_t n = 0; n < order.size(); ++n) order[n] = n;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return table.phases[a].phase < table.phases[b].phase;
  });
  std::vector<SurrogatePhase> sorted;
  for (std::size_t n = 0; n < order.size(); ++n) {
    const SurrogatePhase& row = table.phases[order[n]];
    if (row.phase != int(n))
      throw fail(line_of_row[order[n]],
                 fmt::format("phase {} where phase {} was expected: the phases must be numbered "
                             "0 to {} with none missing or repeated",
                             row.phase, n, order.size() - 1));
    sorted.push_back(row);
  }
  table.phases = std::move(sorted);
  if (reference_lines.empty())
    table.reference_phase =
        int(std::max_element(table.phases.begin(), table.phases.end(),
                             [](const SurrogatePhase& a, const SurrogatePhase& b) {
                               return a.state.volume_ml < b.state.volume_ml;
                             }) -
            table.phases.begin());
  return table;
}

}  // namespace tidal::motion
