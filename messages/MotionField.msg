# Displacement field u(x, t) = a1(x)·v + a2(x)·v' + a3(x), evaluated for one surrogate sample.
# The display samples the reference image at x + u(x, t).
Header header
uint64 surrogate_seq         # header.seq of the SurrogateSample it was evaluated for
uint64 model_hash            # ModelInfo.model_hash of the coefficients used
float64 volume_ml            # v used for the evaluation
float64 flow_ml_s            # v' used for the evaluation
uint32 flags                 # bit set of FLAG_*

uint32 FLAG_EXTRAPOLATED=1   # (v, v') outside the model's training range
uint32 FLAG_SURROGATE_HELD=2 # the surrogate sample was not good (stale, device error, out of
                             # range): v, v' are the last good ones the spirometry service held

uint32[3] size               # voxels along i, j, k
float64[3] spacing_mm
float64[3] origin_mm         # centre of voxel (0,0,0), LPS
float64[9] direction         # row-major 3x3, columns are the i, j, k axes in LPS
float32[] displacement_mm    # x, y, z per voxel, i fastest: 3·size[0]·size[1]·size[2] values
