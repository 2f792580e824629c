# The haptic needle: the tissue table, the needle's force model, the serial device protocol and
# the device calibration. tidal-haptics and tidal-device-emulator share it.
add_library(tidal_haptic STATIC tissue.cpp needle.cpp serial_protocol.cpp)
tidal_include_root(tidal_haptic haptic)
target_link_libraries(tidal_haptic PUBLIC tidal_base tidal_volume tidal_motion)
