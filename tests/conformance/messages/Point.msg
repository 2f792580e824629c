# A small nested type with mixed alignment: padding before x_mm and after weight.
uint8 id
float64 x_mm
int16 weight 7
