// The model service (ARCHITECTURE §2): turns every breathing-surrogate sample into a motion
// field u(x, t) = a1(x)·v + a2(x)·v' + a3(x), evaluated straight into a loaned shared-memory
// slot of /model/field, and describes the model on /model/info (latched).
//
// A ModelService and everything it owns belong to one thread. Loading and construction throw
// ModelServiceError; after that nothing throws and the per-sample path allocates nothing.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <string>

#include "base/error.hpp"
#include "bus/publisher.hpp"
#include "bus/subscriber.hpp"
#include "motion/regression_model.hpp"
#include "msg/model_info.hpp"
#include "msg/motion_field.hpp"
#include "msg/surrogate_sample.hpp"
#include "volume/patient.hpp"

namespace tidal::services::model {

// Something a user must fix before the service can run: the message says what and how.
struct ModelServiceError : Error {
  using Error::Error;
};

struct ModelServiceOptions {
  std::filesystem::path patient;                         // patient package with a1..a3
  int grid = 0;                                          // voxels per axis; 0: the model's own
  std::string surrogate_topic = "/breathing/surrogate";  // SurrogateSample in
  std::string field_topic = "/model/field";              // MotionField out
  std::string info_topic = "/model/info";                // ModelInfo out, latched
  unsigned threads = 2;                                  // evaluation threads (0: one per core)
  int realtime_priority = 0;  // 1..99: SCHED_FIFO for the evaluation threads; 0: normal
};

// What the patient package says about its model, besides the coefficients.
struct LoadedModel {
  motion::RegressionModel model;
  volume::PatientMetadata meta;
};

// Reads the package's model; with grid > 0, resamples its coefficients once onto a coarser
// grid of at most `grid` voxels per axis over the same box. Throws ModelServiceError when the
// file cannot be read, holds no model, or `grid` is not coarser than the model's grid.
LoadedModel load_model(const std::filesystem::path& patient, int grid = 0);

// The grid of at most `voxels` voxels per axis that covers the same box as `grid` (the outer
// faces of its outer voxels), for --grid. Axes already that small are kept.
volume::Geometry coarser_grid(const volume::Geometry& grid, int voxels);

// Trilinear resampling of the model's coefficients onto `grid`, same training range.
motion::RegressionModel resample(const motion::RegressionModel& model,
                                 const volume::Geometry& grid);

// Identifies a model by its grid and coefficients (FNV-1a over their bytes): fields of equal
// hash come from the same coefficients on the same grid.
std::uint64_t model_hash(const motion::RegressionModel& model);

// A grid as the messages carry it (ModelInfo and MotionField): direction row-major.
struct MessageGeometry {
  std::array<std::uint32_t, 3> size{};
  std::array<double, 3> spacing_mm{};
  std::array<double, 3> origin_mm{};
  std::array<double, 9> direction{};
};
MessageGeometry message_geometry(const volume::Geometry& grid);

// The largest |component| of a1, a2 and a3, found once per model: they bound every value of a
// field, |u| ≤ a1·|v| + a2·|v'| + a3, so that a sample whose field would overflow float is
// known without evaluating (or scanning) the field.
struct CoefficientBounds {
  double a1 = 0, a2 = 0, a3 = 0;
  // Whether every value of the field at `state` is a finite float: v and v' finite and within
  // float's range, and the bound within half of it (room for float rounding).
  bool finite_field(const motion::BreathingState& state) const;
};
// Throws ModelServiceError when a coefficient is not finite (no field of it would be).
CoefficientBounds coefficient_bounds(const motion::RegressionModel& model);

// What happened to the surrogate samples so far.
struct ServiceCounters {
  std::uint64_t fields_published = 0;
  std::uint64_t extrapolated = 0;        // published with FLAG_EXTRAPOLATED
  std::uint64_t surrogate_held = 0;      // published with FLAG_SURROGATE_HELD
  std::uint64_t skipped_not_finite = 0;  // v, v' or their field not finite: nothing published
  std::uint64_t skipped_no_slot = 0;     // readers held every slot of /model/field
  std::uint64_t missed = 0;              // surrogate samples the bus overwrote before we read them
};

class ModelService {
 public:
  // Loads the model, creates /model/field and /model/info and publishes the info once.
  // Throws ModelServiceError (model) or bus::Error (topics).
  explicit ModelService(const ModelServiceOptions& options);

  // Evaluates every surrogate sample that has arrived, then sleeps on the topic (futex, no
  // polling) until another arrives or `timeout` passes. Never throws.
  void run_once(std::chrono::nanoseconds timeout);
  // run_once until `stop` is set; `stop` is seen within `wake_every`.
  void run(const std::atomic<bool>& stop,
           std::chrono::nanoseconds wake_every = std::chrono::milliseconds(100));

  const motion::RegressionModel& model() const { return loaded_.model; }
  // Empty when the evaluation threads run at the asked real-time priority (or none was asked).
  const std::string& realtime_problem() const { return team_.realtime_problem(); }
  std::uint64_t hash() const { return hash_; }
  const ServiceCounters& counters() const { return counters_; }

 private:
  void evaluate(const msg::SurrogateSample& sample, std::uint64_t surrogate_seq);
  void publish_info();
  void touch_field_slots();

  ModelServiceOptions options_;
  LoadedModel loaded_;
  std::uint64_t hash_ = 0;
  CoefficientBounds bounds_;
  MessageGeometry geometry_;
  bus::Publisher<msg::ModelInfo> info_;
  bus::Publisher<msg::MotionField> fields_;
  bus::Subscriber<msg::SurrogateSample> surrogate_;
  tidal::ThreadTeam team_;  // started once: a field costs a wake-up, not thread starts
  ServiceCounters counters_;
  bool reported_subscriber_error_ = false;
};

}  // namespace tidal::services::model
