# Describes the motion model a model service evaluates (latched).
Header header
string<=128 patient          # patient package the model came from
uint64 model_hash            # identifies the coefficients; fields of equal hash are comparable
uint32[3] size               # voxels along i, j, k of the published field grid
float64[3] spacing_mm
float64[3] origin_mm         # centre of voxel (0,0,0), LPS
float64[9] direction         # row-major 3x3, columns are the i, j, k axes in LPS
float64 volume_min_ml        # training range of v; outside it the model extrapolates
float64 volume_max_ml
float64 flow_min_ml_s        # training range of v'
float64 flow_max_ml_s
uint32 reference_phase       # phase the displacements point into (maximum inhalation)
uint32 phase_count           # phases the model was fitted on
