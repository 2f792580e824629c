# Every array shape over primitives, strings and a nested type, ending in a trailing array.
bool[3] switches [true, false, true]
uint8[<=8] octets [1, 2, 3]
int16[2] pair
float64[<=4] readings
int64[<=3] counters
string<=8[2] names ["a", "b,c"]
string<=5[<=3] tags
Point[2] corners
tidal_test_msgs/Point[<=3] path
float32[] samples
