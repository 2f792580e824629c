# The virtual needle in patient coordinates, and what it touches.
Header header
float64[3] tip_mm            # needle tip in the reference image, LPS
float64[3] direction         # unit vector from hub to tip
float64 depth_mm             # insertion depth below the skin; 0 outside the body
float64[3] force_n           # force rendered to the user
int32 tissue_label           # label id at the tip (labels.json), 0 outside the body
float32 tissue_hu            # CT value at the tip
uint64 field_seq             # header.seq of the MotionField used, so seen equals felt
