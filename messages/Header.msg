# Common to every stamped Tidal message.
uint64 stamp_ns   # when the data was sampled, ns since the Unix epoch (CLOCK_REALTIME)
uint64 seq        # sequence number within the producing stream, from 1
