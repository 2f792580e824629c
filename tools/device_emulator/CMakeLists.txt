# tidal-device-emulator: a Modbus breathing device and a serial haptic device, for tests and for
# trying a configuration.
# It shares the register map, its codec and the trace reader with tidal-spirometry through
# libs/spirometer (built with TIDAL_MODBUS).
add_library(tidal_device_emulator STATIC faults.cpp)
tidal_include_root(tidal_device_emulator tools/device_emulator)
target_link_libraries(tidal_device_emulator PUBLIC tidal_base)

add_executable(tidal-device-emulator main.cpp haptic.cpp)
target_link_libraries(tidal-device-emulator PRIVATE tidal_device_emulator tidal_spirometer tidal_haptic tidal_program
                                                    PkgConfig::MODBUS CLI11::CLI11 fmt::fmt)
install(TARGETS tidal-device-emulator RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
