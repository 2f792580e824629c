uint8 MODE_A=1
string NAME="x"
float64 PI=3.14159
int32[3] fixed [1, 2, 3]
string<=8 label "ab"
bool flag true
