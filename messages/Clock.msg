# Playback clock: the log time being replayed.
uint64 time_ns               # log time, ns since the Unix epoch
float64 rate                 # playback rate; 0 while paused
