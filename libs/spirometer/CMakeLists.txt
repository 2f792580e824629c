# What a breathing device sends and how a station describes it: Modbus register maps and their
# codec, calibration, recorded traces. tidal-spirometry and tidal-device-emulator share it.
add_library(tidal_spirometer STATIC modbus_map.cpp trace.cpp)
tidal_include_root(tidal_spirometer spirometer)
target_link_libraries(tidal_spirometer PUBLIC tidal_base tidal_config PRIVATE fmt::fmt)
