# A trailing array of a nested type.
uint32 frame
Point[] points
