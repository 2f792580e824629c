# One rendered frame.
Header header
float64 frame_ms             # time to render both eyes
float64 fps                  # frames per second over the last second
uint64 field_seq             # header.seq of the MotionField this frame used
uint32 width
uint32 height
bool stereo
