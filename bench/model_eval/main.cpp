// model_eval: how close the regression model's evaluation u = a1·v + a2·v' + a3 runs to the
// machine's memory bandwidth (ARCHITECTURE §5: ≥ 80 % of memcpy at 128³ on 2 threads).
//
// Per voxel the evaluation reads a1, a2, a3 and writes u: 4 × 12 B = 48 B moved. Two references
// move the same 48 B per voxel on the same threads, timed in the same run with the rounds
// interleaved, so that cache residency and other load affect all three alike; each time is the
// fastest of its rounds:
// - stream: out = a + b + c over the model's own a1, a2, a3 into the same output, split into the
//   same blocks: the evaluation's access pattern (read 3, write 1) with the least arithmetic;
// - memcpy of 24 B per voxel (24 B read + 24 B written).
// stream_ratio = stream_ms ÷ eval_ms, bandwidth_ratio = memcpy_ms ÷ eval_ms.
#include <fmt/format.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <span>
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
  double stream_ms;
  double memcpy_ms;
  double bytes;  // moved by each, per round
};

// The streaming reference's kernel, cloned for the same vector widths as the evaluation's
// (libs/motion/regression_model.cpp), so that only the arithmetic differs.
__attribute__((target_clones("avx512f", "avx2", "default"))) void stream_span(
    const float* __restrict a, const float* __restrict b, const float* __restrict c,
    float* __restrict out, std::size_t count) {
  for (std::size_t n = 0; n < count; ++n) out[n] = a[n] + b[n] + c[n];
}

// The evaluation's split (regression_model.cpp): blocks of 1024 floats, whole cache lines, over
// the team's chunks.
constexpr std::size_t kBlockFloats = 1024;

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
  const std::span<const float> a1 = model.coefficient_values(1), a2 = model.coefficient_values(2),
                               a3 = model.coefficient_values(3);
  auto stream = [&] {
    const std::size_t blocks = (floats + kBlockFloats - 1) / kBlockFloats;
    team.for_chunks(blocks, [&](std::size_t, std::size_t begin, std::size_t end) {
      const std::size_t first = begin * kBlockFloats, last = std::min(floats, end * kBlockFloats);
      if (first < last)
        stream_span(a1.data() + first, a2.data() + first, a3.data() + first, out.data() + first,
                    last - first);
    });
  };
  auto copy = [&] {
    team.for_chunks(source.size(), [&](std::size_t, std::size_t begin, std::size_t end) {
      std::memcpy(target.data() + begin, source.data() + begin, end - begin);
    });
  };
  evaluate(0), stream(), copy();  // warm up: caches, page tables, thread start-up paths
  std::vector<double> eval_ms, stream_ms, memcpy_ms;
  for (int round = 0; round < rounds; ++round) {
    eval_ms.push_back(time_ms([&] { evaluate(round); }));
    stream_ms.push_back(time_ms(stream));
    memcpy_ms.push_back(time_ms(copy));
  }
  // Keep the results observable so that no loop can be dropped.
  if (out[floats / 2] == 12345.0f && target[7] == 3) std::puts("");
  return {n,
          threads,
          fastest(eval_ms),
          fastest(stream_ms),
          fastest(memcpy_ms),
          4.0 * double(floats) * sizeof(float)};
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
                   "  --quick  64³ and 128³ only, few rounds (a smoke test, not a measurement)\n"
                   "  (256³ moves 805 MB a round: past the last-level cache)\n");
      return arg == "--help" || arg == "-h" ? 0 : 2;
    }
  }
  const std::vector<int> grids = quick ? std::vector<int>{64, 128} : std::vector<int>{64, 128, 256};
  if (!json)
    fmt::print("{:>5} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>12} {:>12}\n", "grid", "threads",
               "eval_ms", "stream_ms", "memcpy_ms", "eval_GB/s", "strm_GB/s", "copy_GB/s",
               "ratio_stream", "ratio_memcpy");
  for (int n : grids) {
    const RegressionModel model = make_model(n);
    const int rounds = quick ? 5 : std::max(11, int(64 * 128 * 128 * 128 / model.voxel_count()));
    for (unsigned threads : {1u, 2u}) {
      const Row row = measure(model, n, threads, rounds);
      const double eval_gb_s = row.bytes / row.eval_ms / 1e6,
                   stream_gb_s = row.bytes / row.stream_ms / 1e6,
                   copy_gb_s = row.bytes / row.memcpy_ms / 1e6;
      const double stream_ratio = row.stream_ms / row.eval_ms,
                   memcpy_ratio = row.memcpy_ms / row.eval_ms;
      if (json)
        fmt::print(
            "{{\"grid\":{},\"threads\":{},\"eval_ms\":{:.4f},\"stream_ms\":{:.4f},"
            "\"memcpy_ms\":{:.4f},\"stream_ratio\":{:.4f},\"bandwidth_ratio\":{:.4f},"
            "\"bytes\":{:.0f},\"eval_gb_s\":{:.3f},\"stream_gb_s\":{:.3f},\"memcpy_gb_s\":{:.3f}}}"
            "\n",
            row.grid, row.threads, row.eval_ms, row.stream_ms, row.memcpy_ms, stream_ratio,
            memcpy_ratio, row.bytes, eval_gb_s, stream_gb_s, copy_gb_s);
      else
        fmt::print(
            "{:>4}³ {:>7} {:>9.3f} {:>9.3f} {:>9.3f} {:>9.2f} {:>9.2f} {:>9.2f} {:>12.2f} "
            "{:>12.2f}\n",
            row.grid, row.threads, row.eval_ms, row.stream_ms, row.memcpy_ms, eval_gb_s,
            stream_gb_s, copy_gb_s, stream_ratio, memcpy_ratio);
      std::fflush(stdout);
    }
  }
  return 0;
}
