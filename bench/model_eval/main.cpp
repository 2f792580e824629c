// model_eval: how close the regression model's evaluation u = a1·v + a2·v' + a3 runs to the
// machine's memory bandwidth (ARCHITECTURE §5: ≥ 80 % of memcpy at 128³ on 2 threads).
//
// Per voxel the evaluation reads a1, a2, a3 and writes u: 4 × 12 B = 48 B moved. The reference
// is memcpy of 24 B per voxel (24 B read + 24 B written: the same 48 B), split over the same
// threads the same way, timed in the same run with the rounds interleaved, so that cache
// residency (these arrays largely fit a large L3) and other load affect both alike; each
// time is the fastest of its rounds.
// bandwidth_ratio = evaluation bytes/s ÷ memcpy bytes/s = memcpy_ms ÷ eval_ms.
#include <fmt/format.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string_view>
#include <vector>

#include "motion/regression_model.hpp"

namespace {

using tidal::motion::RegressionModel;
using Clock = std::chrono::steady_clock;

struct Row {
  int grid;
  unsigned threads;
  double eval_ms;
  double memcpy_ms;
  double bytes;  // moved by either, per round
};

// The best round: other processes on a shared 2-core machine only ever add time, so the
// fastest of many interleaved rounds is the closest to what the hardware does.
double fastest(const std::vector<double>& values) {
  return *std::min_element(values.begin(), values.end());
}

RegressionModel make_model(int n) {
  tidal::volume::Geometry grid;
  grid.size = {n, n, n};
  grid.spacing_mm = glm::dvec3(256.0 / n);
  const std::size_t floats = 3 * grid.voxel_count();
  std::vector<float> a1(floats), a2(floats), a3(floats);
  for (std::size_t i = 0; i < floats; ++i) {
    a1[i] = 0.01f * float(i % 97) / 97.0f;
    a2[i] = 0.002f * float(i % 89) / 89.0f;
    a3[i] = -5.0f + float(i % 101) / 10.0f;
  }
  return RegressionModel(grid, std::move(a1), std::move(a2), std::move(a3),
                         {0.0, 600.0, -400.0, 400.0});
}

template <typename Work>
double time_ms(Work&& work) {
  const auto start = Clock::now();
  work();
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

Row measure(const RegressionModel& model, int n, unsigned threads, int rounds) {
  const std::size_t floats = 3 * model.voxel_count();
  std::vector<float> out(floats, 0.0f);  // touched: no page faults
  std::vector<char> source(2 * floats * sizeof(float), 1), target(source.size(), 0);
  tidal::ThreadTeam team(threads);  // as the model service: started once
  auto evaluate = [&](int round) {
    const tidal::motion::BreathingState state{100.0 + round, 50.0 - round};
    if (model.evaluate_into(state, out, team) != tidal::motion::EvaluateStatus::ok)
      std::abort();  // the buffer is sized right; anything else is a bug here
  };
  auto copy = [&] {
    team.for_chunks(source.size(), [&](std::size_t, std::size_t begin, std::size_t end) {
      std::memcpy(target.data() + begin, source.data() + begin, end - begin);
    });
  };
  evaluate(0), copy();  // warm up: caches, page tables, thread start-up paths
  std::vector<double> eval_ms, memcpy_ms;
  for (int round = 0; round < rounds; ++round) {
    eval_ms.push_back(time_ms([&] { evaluate(round); }));
    memcpy_ms.push_back(time_ms(copy));
  }
  // Keep the results observable so that neither loop can be dropped.
  if (out[floats / 2] == 12345.0f && target[7] == 3) std::puts("");
  return {n, threads, fastest(eval_ms), fastest(memcpy_ms), 4.0 * double(floats) * sizeof(float)};
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false, quick = false;
  for (int a = 1; a < argc; ++a) {
    const std::string_view arg = argv[a];
    if (arg == "--json") {
      json = true;
    } else if (arg == "--quick") {
      quick = true;
    } else {
      std::fprintf(stderr,
                   "usage: model_eval [--json] [--quick]\n"
                   "  --json   one JSON object per row\n"
                   "  --quick  64³ and 128³ only, few rounds (a smoke test, not a measurement)\n");
      return arg == "--help" || arg == "-h" ? 0 : 2;
    }
  }
  const std::vector<int> grids = quick ? std::vector<int>{64, 128} : std::vector<int>{64, 128, 256};
  if (!json)
    fmt::print("{:>5} {:>7} {:>10} {:>10} {:>10} {:>10} {:>7}\n", "grid", "threads", "eval_ms",
               "memcpy_ms", "eval_GB/s", "copy_GB/s", "ratio");
  for (int n : grids) {
    const RegressionModel model = make_model(n);
    const int rounds = quick ? 5 : std::max(11, int(64 * 128 * 128 * 128 / model.voxel_count()));
    for (unsigned threads : {1u, 2u}) {
      const Row row = measure(model, n, threads, rounds);
      const double eval_gb_s = row.bytes / row.eval_ms / 1e6,
                   copy_gb_s = row.bytes / row.memcpy_ms / 1e6;
      const double ratio = row.memcpy_ms / row.eval_ms;
      if (json)
        fmt::print(
            "{{\"grid\":{},\"threads\":{},\"eval_ms\":{:.4f},\"memcpy_ms\":{:.4f},"
            "\"bandwidth_ratio\":{:.4f},\"bytes\":{:.0f},\"eval_gb_s\":{:.3f},\"memcpy_gb_s\":{:."
            "3f}}}\n",
            row.grid, row.threads, row.eval_ms, row.memcpy_ms, ratio, row.bytes, eval_gb_s,
            copy_gb_s);
      else
        fmt::print("{:>4}³ {:>7} {:>10.3f} {:>10.3f} {:>10.2f} {:>10.2f} {:>7.2f}\n", row.grid,
                   row.threads, row.eval_ms, row.memcpy_ms, eval_gb_s, copy_gb_s, ratio);
      std::fflush(stdout);
    }
  }
  return 0;
}
