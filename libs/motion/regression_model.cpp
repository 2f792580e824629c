#include "motion/regression_model.hpp"

#include <fmt/format.h>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <utility>

#include "base/parallel.hpp"
#include "motion/field_algebra.hpp"

namespace tidal::motion {

using volume::DisplacementField;
using volume::Geometry;

static_assert(sizeof(glm::vec3) == 3 * sizeof(float), "fields must be flat x, y, z floats");

namespace {

std::span<const float> flat(const DisplacementField& field) {
  return {reinterpret_cast<const float*>(field.voxels.data()), 3 * field.voxels.size()};
}

// The kernel the model exists for: four streams, no dependencies, so that -O3 vectorises it
// and it runs at memory bandwidth (bench/model_eval measures that). Cloned for wider vectors,
// picked at load time by the CPU: with 16-byte SSE2 alone it stays well below memcpy, which
// glibc runs with the widest vectors the CPU has, when the arrays sit in a large L3.
__attribute__((target_clones("avx512f", "avx2", "default"))) void evaluate_span(
    const float* __restrict a1, const float* __restrict a2, const float* __restrict a3,
    float volume_ml, float flow_ml_s, float* __restrict out, std::size_t count) {
  for (std::size_t n = 0; n < count; ++n) out[n] = a1[n] * volume_ml + a2[n] * flow_ml_s + a3[n];
}

// a_k += P_kj · u_j, the streamed fit's one pass over a phase.
void accumulate_span(const float* __restrict u, float p1, float p2, float p3, float* __restrict a1,
                     float* __restrict a2, float* __restrict a3, std::size_t count) {
  for (std::size_t n = 0; n < count; ++n) {
    a1[n] += p1 * u[n];
    a2[n] += p2 * u[n];
    a3[n] += p3 * u[n];
  }
}

// Work is split in blocks of whole cache lines so that no two threads write the same line.
constexpr std::size_t kBlockFloats = 1024;

template <typename Body>
void for_each_block(std::size_t count, ThreadTeam& team, Body&& body) {
  const std::size_t blocks = (count + kBlockFloats - 1) / kBlockFloats;
  team.for_chunks(blocks, [&](std::size_t, std::size_t begin, std::size_t end) {
    const std::size_t first = begin * kBlockFloats, last = std::min(count, end * kBlockFloats);
    if (first < last) body(first, last - first);
  });
}

// Eigenvalues of a symmetric 3×3 matrix, ascending (the trigonometric closed form).
std::array<double, 3> symmetric_eigenvalues(const double m[3][3]) {
  const double off = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
  const double trace_third = (m[0][0] + m[1][1] + m[2][2]) / 3;
  if (off == 0) {
    std::array<double, 3> diagonal = {m[0][0], m[1][1], m[2][2]};
    std::sort(diagonal.begin(), diagonal.end());
    return diagonal;
  }
  const double d0 = m[0][0] - trace_third, d1 = m[1][1] - trace_third, d2 = m[2][2] - trace_third;
  const double scale = std::sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2 * off) / 6);
  // B = (M - trace/3 · I) / scale; its determinant / 2 is cos(3θ).
  const double b[3][3] = {{d0 / scale, m[0][1] / scale, m[0][2] / scale},
                          {m[0][1] / scale, d1 / scale, m[1][2] / scale},
                          {m[0][2] / scale, m[1][2] / scale, d2 / scale}};
  const double det_b = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) -
                       b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0]) +
                       b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
  const double angle = std::acos(std::clamp(det_b / 2, -1.0, 1.0)) / 3;
  const double largest = trace_third + 2 * scale * std::cos(angle);
  const double smallest = trace_third + 2 * scale * std::cos(angle + 2 * std::numbers::pi / 3);
  return {smallest, 3 * trace_third - largest - smallest, largest};
}

// Why a surrogate cannot be fitted, in the user's words.
std::string degeneracy_reason(std::span<const BreathingState> phases) {
  auto [v_low, v_high] = std::minmax_element(
      phases.begin(), phases.end(),
      [](const BreathingState& a, const BreathingState& b) { return a.volume_ml < b.volume_ml; });
  auto [f_low, f_high] = std::minmax_element(
      phases.begin(), phases.end(),
      [](const BreathingState& a, const BreathingState& b) { return a.flow_ml_s < b.flow_ml_s; });
  if (v_low->volume_ml == v_high->volume_ml)
    return fmt::format("every phase has the same volume ({:g} ml)", v_low->volume_ml);
  if (f_low->flow_ml_s == 0 && f_high->flow_ml_s == 0) return "the flow v' is 0 in every phase";
  if (f_low->flow_ml_s == f_high->flow_ml_s)
    return fmt::format("every phase has the same flow ({:g} ml/s)", f_low->flow_ml_s);
  return "the flow v' is (nearly) a linear function of the volume v";
}

}  // namespace

RegressionModel::RegressionModel(const Geometry& grid, std::vector<float> a1, std::vector<float> a2,
                                 std::vector<float> a3, const SurrogateRange& training)
    : grid_(grid), a1_(std::move(a1)), a2_(std::move(a2)), a3_(std::move(a3)), training_(training) {
  if (std::string problem = grid_.problem(); !problem.empty())
    throw ModelError(fmt::format("motion model: unusable grid: {}", problem));
  const std::size_t expected = 3 * grid_.voxel_count();
  for (const auto* a : {&a1_, &a2_, &a3_})
    if (a->size() != expected)
      throw ModelError(
          fmt::format("motion model: a coefficient holds {} values, but the grid {} "
                      "needs 3 × {} = {}",
                      a->size(), grid_.describe(), grid_.voxel_count(), expected));
}

RegressionModel RegressionModel::from_fields(const DisplacementField& a1,
                                             const DisplacementField& a2,
                                             const DisplacementField& a3,
                                             const SurrogateRange& training) {
  if (!a1.geometry.same_grid(a2.geometry) || !a1.geometry.same_grid(a3.geometry))
    throw ModelError(
        fmt::format("motion model: the coefficients lie on different grids ({}, {}, {})",
                    a1.geometry.describe(), a2.geometry.describe(), a3.geometry.describe()));
  auto values = [](const DisplacementField& a) {
    std::span<const float> v = flat(a);
    return std::vector<float>(v.begin(), v.end());
  };
  return RegressionModel(a1.geometry, values(a1), values(a2), values(a3), training);
}

std::span<const float> RegressionModel::coefficient_values(int k) const {
  switch (k) {
    case 1:
      return a1_;
    case 2:
      return a2_;
    case 3:
      return a3_;
  }
  throw std::out_of_range(fmt::format("motion model: no coefficient a{}, only a1, a2, a3", k));
}

DisplacementField RegressionModel::coefficient(int k) const {
  std::span<const float> values = coefficient_values(k);
  DisplacementField field(grid_);
  std::memcpy(field.voxels.data(), values.data(), values.size_bytes());
  return field;
}

EvaluateStatus RegressionModel::evaluate_into(const BreathingState& state, std::span<float> out,
                                              ThreadTeam& team) const noexcept {
  if (out.size() != a1_.size()) return EvaluateStatus::wrong_buffer_size;
  if (!std::isfinite(state.volume_ml) || !std::isfinite(state.flow_ml_s))
    return EvaluateStatus::not_finite;
  const float volume_ml = float(state.volume_ml), flow_ml_s = float(state.flow_ml_s);
  for_each_block(out.size(), team, [&](std::size_t first, std::size_t count) {
    evaluate_span(a1_.data() + first, a2_.data() + first, a3_.data() + first, volume_ml, flow_ml_s,
                  out.data() + first, count);
  });
  return EvaluateStatus::ok;
}

DisplacementField RegressionModel::evaluate(const BreathingState& state, unsigned threads) const {
  DisplacementField field(grid_);
  const std::span<float> out(reinterpret_cast<float*>(field.voxels.data()), a1_.size());
  ThreadTeam team(threads);
  if (evaluate_into(state, out, team) == EvaluateStatus::not_finite)
    throw ModelError(fmt::format("motion model: cannot evaluate at v = {} ml, v' = {} ml/s",
                                 state.volume_ml, state.flow_ml_s));
  return field;
}

double surrogate_condition_number(std::span<const BreathingState> phases) {
  double gram[3][3] = {};
  for (const BreathingState& s : phases) {
    const double row[3] = {s.volume_ml, s.flow_ml_s, 1.0};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) gram[a][b] += row[a] * row[b];
  }
  double norm[3];
  for (int a = 0; a < 3; ++a) norm[a] = std::sqrt(gram[a][a]);
  if (norm[0] == 0 || norm[1] == 0 || norm[2] == 0) return std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) gram[a][b] /= norm[a] * norm[b];
  const std::array<double, 3> eigen = symmetric_eigenvalues(gram);
  if (!(eigen[0] > 0)) return std::numeric_limits<double>::infinity();
  return eigen[2] / eigen[0];
}

RegressionModel fit_regression_model(std::span<const BreathingState> phases,
                                     const FieldLoader& load_field, const FitOptions& options,
                                     FitReport* report) {
  const std::size_t count = phases.size();
  if (count < 3)
    throw ModelError(
        fmt::format("motion model: a fit needs at least 3 phases (v, v' and an "
                    "offset per voxel), got {}",
                    count));
  for (std::size_t j = 0; j < count; ++j)
    if (!std::isfinite(phases[j].volume_ml) || !std::isfinite(phases[j].flow_ml_s))
      throw ModelError(
          fmt::format("motion model: phase {} has v = {} ml, v' = {} ml/s; both "
                      "must be finite numbers",
                      j, phases[j].volume_ml, phases[j].flow_ml_s));
  const double condition = surrogate_condition_number(phases);
  if (!(condition <= kMaxConditionNumber))
    throw ModelError(fmt::format(
        "motion model: the surrogate cannot separate v from v': {}, so SᵀS is singular "
        "(condition number {:.3g}, columns scaled; at most {:g} is accepted). Fit on phases "
        "of different depths from both inhalation and exhalation.",
        degeneracy_reason(phases), condition, kMaxConditionNumber));

  // P = (SᵀS)⁻¹Sᵀ, solved on centred (v, v') where the 3×3 system splits into a 2×2 one and
  // the mean: algebraically the same P, without the cancellation between v and the offset.
  double v_mean = 0, f_mean = 0;
  for (const BreathingState& s : phases) v_mean += s.volume_ml, f_mean += s.flow_ml_s;
  v_mean /= double(count), f_mean /= double(count);
  double svv = 0, svf = 0, sff = 0;
  for (const BreathingState& s : phases) {
    const double dv = s.volume_ml - v_mean, df = s.flow_ml_s - f_mean;
    svv += dv * dv, svf += dv * df, sff += df * df;
  }
  const double det = svv * sff - svf * svf;
  std::vector<std::array<double, 3>> p(count);
  for (std::size_t j = 0; j < count; ++j) {
    const double dv = phases[j].volume_ml - v_mean, df = phases[j].flow_ml_s - f_mean;
    p[j][0] = (sff * dv - svf * df) / det;
    p[j][1] = (svv * df - svf * dv) / det;
    p[j][2] = 1.0 / double(count) - v_mean * p[j][0] - f_mean * p[j][1];
  }

  Geometry grid;
  std::vector<float> a1, a2, a3;
  ThreadTeam team(options.threads);
  for (std::size_t j = 0; j < count; ++j) {
    const DisplacementField u = load_field(j);
    const std::string what = fmt::format("motion model: the field of phase {}", j);
    auto require_usable_field = [&] {
      try {
        require_usable(u, what);
      } catch (const FieldError& error) {
        throw ModelError(error.what());
      }
    };
    if (j == 0) {
      require_usable_field();
      grid = u.geometry;
      a1.assign(3 * grid.voxel_count(), 0.0f);
      a2.assign(a1.size(), 0.0f);
      a3.assign(a1.size(), 0.0f);
    } else {
      if (!u.geometry.same_grid(grid))
        throw ModelError(
            fmt::format("{} lies on {} (origin {:g}, {:g}, {:g} mm), but phase 0 on "
                        "{} (origin {:g}, {:g}, {:g} mm); every phase must share "
                        "one grid: resample them onto the reference phase's grid",
                        what, u.geometry.describe(), u.geometry.origin_mm.x, u.geometry.origin_mm.y,
                        u.geometry.origin_mm.z, grid.describe(), grid.origin_mm.x, grid.origin_mm.y,
                        grid.origin_mm.z));
      require_usable_field();
    }
    const float* values = flat(u).data();
    const float p1 = float(p[j][0]), p2 = float(p[j][1]), p3 = float(p[j][2]);
    for_each_block(a1.size(), team, [&](std::size_t first, std::size_t n) {
      accumulate_span(values + first, p1, p2, p3, a1.data() + first, a2.data() + first,
                      a3.data() + first, n);
    });
    if (options.progress) options.progress(j + 1, count);
  }

  SurrogateRange training{phases[0].volume_ml, phases[0].volume_ml, phases[0].flow_ml_s,
                          phases[0].flow_ml_s};
  for (const BreathingState& s : phases) {
    training.volume_min_ml = std::min(training.volume_min_ml, s.volume_ml);
    training.volume_max_ml = std::max(training.volume_max_ml, s.volume_ml);
    training.flow_min_ml_s = std::min(training.flow_min_ml_s, s.flow_ml_s);
    training.flow_max_ml_s = std::max(training.flow_max_ml_s, s.flow_ml_s);
  }
  if (report) *report = FitReport{count, condition, std::move(p)};
  return RegressionModel(grid, std::move(a1), std::move(a2), std::move(a3), training);
}

ModelResidual model_residual(const RegressionModel& model, const BreathingState& state,
                             const DisplacementField& u, unsigned threads) {
  if (!u.geometry.same_grid(model.grid()) || u.voxels.size() != model.voxel_count())
    throw ModelError(
        fmt::format("motion model: a field on {} cannot be compared with a model on {}",
                    u.geometry.describe(), model.grid().describe()));
  const DisplacementField phi = model.evaluate(state, threads);
  const std::size_t voxels = u.voxels.size();
  std::vector<ModelResidual> partial(chunk_count(voxels, threads));
  parallel_for_chunks(voxels, threads, [&](std::size_t chunk, std::size_t begin, std::size_t end) {
    ModelResidual part;
    for (std::size_t n = begin; n < end; ++n) {
      const double error = glm::length(glm::dvec3(phi.voxels[n]) - glm::dvec3(u.voxels[n]));
      part.mean_mm += error;
      part.max_mm = std::max(part.max_mm, error);
    }
    partial[chunk] = part;
  });
  ModelResidual total;
  for (const ModelResidual& part : partial) {
    total.mean_mm += part.mean_mm;
    total.max_mm = std::max(total.max_mm, part.max_mm);
  }
  total.mean_mm /= double(voxels);
  return total;
}

}  // namespace tidal::motion
