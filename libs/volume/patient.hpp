// The patient package: one OpenVDB file with everything the station needs about a virtual
// patient — the reference CT, its labels, the motion model's coefficient fields and the
// surrogate range they were fitted on (ARCHITECTURE §1, eq. 2: φ(x,t) = a1·v + a2·v' + a3).
//
// Layout (docs/files.md): grids "ct" (FloatGrid, HU, every voxel stored), "labels" (Int32Grid,
// background 0, only labelled voxels stored), "a1", "a2", "a3" (Vec3fGrid, mm per ml, mm per
// ml/s, mm; LPS components). All grids share one voxel grid; its Geometry is each grid's
// transform and, exactly, the file metadata size, spacing_mm, origin_mm, direction_i/j/k.
// After the OpenVDB data comes a 24-byte integrity trailer (magic, version, CRC-32, length),
// checked before OpenVDB parses a byte, so a damaged file is an error, never a crash or a
// different patient.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "volume/io_error.hpp"
#include "volume/volume.hpp"

namespace tidal::volume {

// The layout version write_patient writes; read_patient refuses newer ones.
inline constexpr int kPatientFormatVersion = 1;

struct PatientMetadata {
  // The surrogate values the model was fitted on: outside them it extrapolates.
  double volume_min_ml = 0, volume_max_ml = 0;
  double flow_min_ml_s = 0, flow_max_ml_s = 0;
  int reference_phase = 0;  // the 4D CT phase that the fields point into
  int phase_count = 0;      // phases the model was fitted on (0: no model yet)
  std::string units = "ct HU; a1 mm/ml; a2 mm/(ml/s); a3 mm; positions mm LPS";
  std::string provenance;                      // free text: where the CT and the model came from
  int format_version = kPatientFormatVersion;  // as read; write_patient writes the current one
};

struct PatientPackage {
  Image ct;
  Labels labels;                                // on the CT's grid
  std::optional<DisplacementField> a1, a2, a3;  // all three or none, on the CT's grid
  PatientMetadata meta;
};

// Throws IoError if the file cannot be read, lacks the integrity trailer or fails its check
// (cut short, damaged, or written before Tidal checked packages), is not a patient package,
// is of a newer format version, or lacks a grid or a metadata key.
PatientPackage read_patient(const std::filesystem::path& path);
// Writes through an AtomicFile, so that a reader never sees half a package and a failed
// write leaves the file that was there. Throws IoError if the grids do not share the CT's
// geometry, or the file cannot be written.
void write_patient(const std::filesystem::path& path, const PatientPackage& patient);

}  // namespace tidal::volume
