# State of a haptic input device, as read from it and as commanded to it.
Header header
string<=32 device            # device name from the configuration
float64[3] position_mm       # stylus tip in the device frame
float64[4] orientation       # unit quaternion w, x, y, z
float64[3] force_n           # force commanded to the device
uint32 buttons               # one bit per button, pressed = 1
uint32 status                # bit set of STATUS_*
uint64 device_seq            # the device's own sequence number of this reading; 0: it has none

uint32 STATUS_CONNECTED=1
uint32 STATUS_FORCE_ENABLED=2
uint32 STATUS_FORCE_CLAMPED=4  # commanded force exceeded the device's limit
uint32 STATUS_FAULT=8
