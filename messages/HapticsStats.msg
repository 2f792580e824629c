# The haptic loop over the last second (tidal-haptics publishes one a second).
Header header
float64 period_p50_us        # time between tick starts
float64 period_p99_us
float64 period_max_us
float64 compute_p99_us       # work of a tick: device read to publish
uint64 ticks                 # since start
uint64 overruns              # since start: ticks that began after their deadline had passed
uint64 device_faults         # since start: ticks without a good device reading
uint64 field_seq             # header.seq of the newest MotionField used
bool realtime                # running at SCHED_FIFO
int32 priority               # its SCHED_FIFO priority; 0 at normal priority
bool memory_locked           # mlockall succeeded
