# One field of every primitive type, each with a default at the edge of its range,
# and constants of several kinds.
bool flag true
byte raw_byte 255
char letter 65
int8 small -128
uint8 small_unsigned 200
int16 medium -32768
uint16 medium_unsigned 65535
int32 large -2147483648
uint32 large_unsigned 4294967295
int64 huge -9223372036854775808
uint64 huge_unsigned 18446744073709551615
float32 ratio 0.25
float64 precise -1.5e-3
string<=24 label "it's # not a comment"
string<=4 empty_label

bool YES=True
int64 MIN_HUGE=-9223372036854775808
uint64 MAX_HUGE=0xFFFFFFFFFFFFFFFF
float64 PI=3.14159
string GREETING="hello, \"world\""  # the comment is not part of the value
