# One breathing-surrogate sample, calibrated to lung volume (paper: spirometry v(t)).
Header header
float64 volume_ml      # v: lung volume above the baseline after drift correction [ml]
float64 flow_ml_s      # v': causal derivative of the volume [ml/s]
float64 raw            # the device's value before calibration, in device units
uint32 quality         # bit set of QUALITY_* flags; 0 means good

uint32 QUALITY_STALE=1          # no new device value within the expected period
uint32 QUALITY_OUT_OF_RANGE=2   # value outside the configured physiological range
uint32 QUALITY_DEVICE_ERROR=4   # the device failed; reconnecting
uint32 QUALITY_DRIFT_CORRECTED=8 # the baseline was moved by drift correction in this sample

string<=32 source      # backend that produced it: modbus-rtu, modbus-tcp, hid, v4l2, sim, file
