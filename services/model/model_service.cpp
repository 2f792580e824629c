#include "services/model/model_service.hpp"

#include <fmt/format.h>
#include <fmt/std.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <ctime>
#include <limits>
#include <thread>
#include <utility>
#include <vector>

#include "base/clock.hpp"
#include "volume/sampling.hpp"

namespace tidal::services::model {

namespace {

// FNV-1a, 64 bit.
class Fnv1a {
 public:
  void add(const void* data, std::size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < bytes; ++i) hash_ = (hash_ ^ p[i]) * 0x100000001b3ull;
  }
  std::uint64_t value() const { return hash_; }

 private:
  std::uint64_t hash_ = 0xcbf29ce484222325ull;
};

}  // namespace

volume::Geometry coarser_grid(const volume::Geometry& grid, int voxels) {
  volume::Geometry coarse = grid;
  for (int axis = 0; axis < 3; ++axis) {
    const int size = std::min(voxels, grid.size[axis]);
    // Same box: size·spacing is kept, and the first voxel centre moves half a new voxel in.
    coarse.size[axis] = size;
    coarse.spacing_mm[axis] = grid.spacing_mm[axis] * grid.size[axis] / size;
  }
  const glm::dvec3 corner_ijk = glm::dvec3(-0.5);  // outer face of voxel (0, 0, 0)
  const glm::dvec3 corner_mm = grid.to_xyz(corner_ijk);
  coarse.origin_mm = corner_mm + grid.direction * (coarse.spacing_mm * 0.5);
  return coarse;
}

motion::RegressionModel resample(const motion::RegressionModel& model,
                                 const volume::Geometry& grid) {
  volume::DisplacementField coefficients[3];
  for (int k = 0; k < 3; ++k) {
    const volume::DisplacementField fine = model.coefficient(k + 1);
    volume::DisplacementField& coarse = coefficients[k];
    coarse = volume::DisplacementField(grid);
    for (int z = 0; z < grid.size.z; ++z)
      for (int y = 0; y < grid.size.y; ++y)
        for (int x = 0; x < grid.size.x; ++x)
          coarse.at(x, y, z) = volume::sample_linear(fine, grid.to_xyz(glm::dvec3(x, y, z)));
  }
  return motion::RegressionModel::from_fields(coefficients[0], coefficients[1], coefficients[2],
                                              model.training_range());
}

LoadedModel load_model(const std::filesystem::path& patient, int grid) {
  volume::PatientPackage package;
  try {
    package = volume::read_patient(patient);
  } catch (const std::exception& error) {
    throw ModelServiceError(
        fmt::format("cannot load the patient package {}: {}", patient, error.what()));
  }
  if (!package.a1 || !package.a2 || !package.a3)
    throw ModelServiceError(fmt::format(
        "{} holds no motion model (no a1, a2, a3 grids): fit one with `tidal model fit` "
        "(docs/motion-model.md)",
        patient));
  const motion::SurrogateRange training{package.meta.volume_min_ml, package.meta.volume_max_ml,
                                        package.meta.flow_min_ml_s, package.meta.flow_max_ml_s};
  motion::RegressionModel model = [&] {
    try {
      return motion::RegressionModel::from_fields(*package.a1, *package.a2, *package.a3, training);
    } catch (const std::exception& error) {
      throw ModelServiceError(fmt::format("{}: unusable motion model: {}", patient, error.what()));
    }
  }();
  if (grid != 0) {
    const glm::ivec3 size = model.grid().size;
    const int largest = std::max({size.x, size.y, size.z});
    if (grid < 2 || grid >= largest)
      throw ModelServiceError(fmt::format(
          "--grid {} is not coarser than the model's grid ({}): give 2 … {}, or leave it out", grid,
          model.grid().describe(), largest - 1));
    model = resample(model, coarser_grid(model.grid(), grid));
  }
  return {std::move(model), std::move(package.meta)};
}

std::uint64_t model_hash(const motion::RegressionModel& model) {
  Fnv1a hash;
  const volume::Geometry& g = model.grid();
  const int size[3] = {g.size.x, g.size.y, g.size.z};
  hash.add(size, sizeof size);
  hash.add(&g.spacing_mm, sizeof g.spacing_mm);
  hash.add(&g.origin_mm, sizeof g.origin_mm);
  hash.add(&g.direction, sizeof g.direction);
  for (int k = 1; k <= 3; ++k) {
    const std::span<const float> values = model.coefficient_values(k);
    hash.add(values.data(), values.size_bytes());
  }
  return hash.value();
}

CoefficientBounds coefficient_bounds(const motion::RegressionModel& model) {
  double largest[3] = {};
  for (int k = 1; k <= 3; ++k)
    for (const float value : model.coefficient_values(k)) {
      if (!std::isfinite(value))
        throw ModelServiceError(
            fmt::format("the model's a{} holds {}: no field of it would be finite; fit the "
                        "model again (tidal model fit)",
                        k, value));
      largest[k - 1] = std::max(largest[k - 1], double(std::abs(value)));
    }
  return {largest[0], largest[1], largest[2]};
}

bool CoefficientBounds::finite_field(const motion::BreathingState& state) const {
  constexpr double kFloatMax = std::numeric_limits<float>::max();
  const double v = std::abs(state.volume_ml), flow = std::abs(state.flow_ml_s);
  // Written so that NaN fails every comparison.
  return v <= kFloatMax && flow <= kFloatMax && a1 * v + a2 * flow + a3 <= kFloatMax / 2;
}

MessageGeometry message_geometry(const volume::Geometry& grid) {
  MessageGeometry m;
  for (int axis = 0; axis < 3; ++axis) {
    m.size[axis] = std::uint32_t(grid.size[axis]);
    m.spacing_mm[axis] = grid.spacing_mm[axis];
    m.origin_mm[axis] = grid.origin_mm[axis];
  }
  for (int row = 0; row < 3; ++row)
    for (int column = 0; column < 3; ++column)
      m.direction[row * 3 + column] = grid.direction[column][row];  // glm is column-major
  return m;
}

ModelService::ModelService(const ModelServiceOptions& options)
    : options_(options),
      loaded_(load_model(options.patient, options.grid)),
      hash_(model_hash(loaded_.model)),
      bounds_(coefficient_bounds(loaded_.model)),
      geometry_(message_geometry(loaded_.model.grid())),
      info_(options.info_topic),
      fields_(options.field_topic,
              {.slots = 0, .trailing_capacity = 3 * loaded_.model.voxel_count()}),
      surrogate_(options.surrogate_topic),
      team_({options.threads, options.realtime_priority}) {
  touch_field_slots();
  publish_info();
}

void ModelService::touch_field_slots() {
  // Fault every slot's pages into this process now: otherwise each slot's first field pays
  // for ~6000 page faults at 128³ (its first use, tens of ms at 256³) on the hot path.
  std::vector<bus::Loan<msg::MotionField>> loans;
  while (bus::Loan<msg::MotionField> loan = fields_.loan()) {
    std::memset(loan->displacement_mm.data(), 0, loan->displacement_mm.capacity() * sizeof(float));
    loans.push_back(std::move(loan));
  }
}  // unpublished, the loans go back to the topic

void ModelService::publish_info() {
  msg::ModelInfo info;
  info.header.stamp_ns = realtime_ns();
  info.header.seq = 1;
  info.patient = options_.patient.filename().string();
  info.model_hash = hash_;
  info.size = geometry_.size;
  info.spacing_mm = geometry_.spacing_mm;
  info.origin_mm = geometry_.origin_mm;
  info.direction = geometry_.direction;
  const motion::SurrogateRange& range = loaded_.model.training_range();
  info.volume_min_ml = range.volume_min_ml;
  info.volume_max_ml = range.volume_max_ml;
  info.flow_min_ml_s = range.flow_min_ml_s;
  info.flow_max_ml_s = range.flow_max_ml_s;
  info.reference_phase = std::uint32_t(loaded_.meta.reference_phase);
  info.phase_count = std::uint32_t(loaded_.meta.phase_count);
  info_.publish(info);
}

void ModelService::evaluate(const msg::SurrogateSample& sample, std::uint64_t surrogate_seq) {
  const motion::BreathingState state{sample.volume_ml, sample.flow_ml_s};
  if (!bounds_.finite_field(state)) {
    ++counters_.skipped_not_finite;
    // A failing device can send nothing but NaN at 100 Hz: log the first few, then every 1000th.
    const std::uint64_t skipped = counters_.skipped_not_finite;
    if (skipped <= 10 || skipped % 1000 == 0)
      fmt::print(stderr,
                 "tidal-model: surrogate sample {} has v = {}, v' = {}, whose field would not be "
                 "finite: skipped ({} so far)\n",
                 surrogate_seq, state.volume_ml, state.flow_ml_s, skipped);
    return;
  }
  bus::Loan<msg::MotionField> field = fields_.loan();
  if (!field) {
    ++counters_.skipped_no_slot;
    return;
  }
  const std::size_t values = 3 * loaded_.model.voxel_count();
  field->displacement_mm.resize(values);  // the capacity is exactly this (constructor)
  // Straight into shared memory: the field is never copied. A checked state cannot fail here.
  if (loaded_.model.evaluate_into(state, {field->displacement_mm.data(), values}, team_) !=
      motion::EvaluateStatus::ok)
    return;  // the unpublished loan goes back to the topic
  field->header.stamp_ns = sample.header.stamp_ns;
  field->header.seq = fields_.published() + 1;
  field->surrogate_seq = surrogate_seq;
  field->model_hash = hash_;
  field->volume_ml = state.volume_ml;
  field->flow_ml_s = state.flow_ml_s;
  field->flags = 0;
  if (loaded_.model.extrapolates(state)) {
    field->flags |= msg::MotionField::FLAG_EXTRAPOLATED;
    ++counters_.extrapolated;
  }
  // Drift correction is a good sample's normal business; anything else means held values.
  if ((sample.quality & ~msg::SurrogateSample::QUALITY_DRIFT_CORRECTED) != 0) {
    field->flags |= msg::MotionField::FLAG_SURROGATE_HELD;
    ++counters_.surrogate_held;
  }
  field->size = geometry_.size;
  field->spacing_mm = geometry_.spacing_mm;
  field->origin_mm = geometry_.origin_mm;
  field->direction = geometry_.direction;
  fields_.publish(std::move(field));
  ++counters_.fields_published;
}

void ModelService::run_once(std::chrono::nanoseconds timeout) {
  while (bus::Sample<msg::SurrogateSample> sample = surrogate_.next())
    evaluate(*sample, sample->header.seq);
  counters_.missed = surrogate_.missed();
  switch (surrogate_.wait(timeout)) {
    case bus::WaitResult::Ready:
    case bus::WaitResult::Timeout:
      reported_subscriber_error_ = false;
      return;
    case bus::WaitResult::Error:
      // A topic of another type or a broken file: say so once, and look again later rather
      // than spin, in case a right publisher replaces it.
      if (!reported_subscriber_error_)
        fmt::print(stderr, "tidal-model: cannot read {}: {}\n", surrogate_.topic(),
                   surrogate_.error());
      reported_subscriber_error_ = true;
      std::this_thread::sleep_for(timeout);
      return;
  }
}

void ModelService::run(const std::atomic<bool>& stop, std::chrono::nanoseconds wake_every) {
  while (!stop.load(std::memory_order_relaxed)) run_once(wake_every);
}

}  // namespace tidal::services::model
