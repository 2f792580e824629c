# Errors on lines 3, 4 and 5 (line 6 is fine); tidal-msggen must report all three.
uint32 good
string name
float32[] samples
uint8 level 300
float64 ok 1.5
