# What `tidal record --fields digest` keeps of a MotionField: every field of it but the voxels,
# and a hash of the voxels' bytes, so that two runs' fields compare bit for bit at a few bytes.
Header header                # the field's header, as published
uint64 surrogate_seq         # header.seq of the SurrogateSample it was evaluated for
uint64 model_hash            # ModelInfo.model_hash of the coefficients used
float64 volume_ml            # v used for the evaluation
float64 flow_ml_s            # v' used for the evaluation
uint32 flags                 # the field's flags (MotionField.FLAG_*)
uint32[3] size               # voxels along i, j, k
float64[3] spacing_mm
float64[3] origin_mm         # centre of voxel (0,0,0), LPS
float64[9] direction         # row-major 3x3, columns are the i, j, k axes in LPS
uint64 displacement_count    # values in the field's displacement_mm (3 per voxel)
uint64 displacement_xxh3     # XXH3_64bits (seed 0) of displacement_mm's bytes, float32 little-endian
