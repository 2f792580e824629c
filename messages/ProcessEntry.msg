# One supervised process of a station.
string<=32 name
int32 pid                    # 0 while not running
uint8 state                  # STATE_*
uint32 restarts
int32 exit_code              # last exit status; negative: killed by that signal

uint8 STATE_WAITING=0        # waiting for its `after` processes
uint8 STATE_STARTING=1
uint8 STATE_READY=2          # has published its first sample
uint8 STATE_EXITED=3
uint8 STATE_FAILED=4         # out of restarts
uint8 STATE_STOPPING=5
