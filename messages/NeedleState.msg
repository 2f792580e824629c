# The virtual needle in patient coordinates, and what it touches.
Header header
float64[3] tip_mm            # needle tip in the reference image, LPS: x + u(x) of tip_patient_mm
float64[3] tip_patient_mm    # needle tip where it is seen, in the breathing patient (mm, LPS)
float64[3] direction         # unit vector from hub to tip
float64 depth_mm             # insertion depth below the skin; 0 outside the body
float64[3] force_n           # force rendered to the user, patient frame
float64 axial_force_n        # along direction (+: pulls the needle in), before ramp and clamp
int32 tissue_label           # label id at the tip (labels.json), 0 outside the body
float32 tissue_hu            # CT value at the tip
uint64 field_seq             # header.seq of the MotionField used, so seen equals felt; 0: none
uint8 phase                  # PHASE_*
uint8 layers                 # surfaces punctured on the way in (skin, liver capsule, ...)
uint32 flags                 # bit set of FLAG_*

uint8 PHASE_OUTSIDE=0
uint8 PHASE_TOUCHING=1       # pressing on a surface that has not given yet
uint8 PHASE_PUNCTURED=2      # the surface just gave
uint8 PHASE_INSERTED=3
uint8 PHASE_RETRACTING=4

uint32 FLAG_FIELD_STALE=1    # no new MotionField for longer than field_stale_ms: the last one held
uint32 FLAG_NO_FIELD=2       # no MotionField yet: u = 0 (the reference anatomy, not breathing)
uint32 FLAG_DEVICE_FAULT=4   # the device failed or is gone: force 0, reconnecting
uint32 FLAG_FORCE_CLAMPED=8  # the force exceeded the device's limit
