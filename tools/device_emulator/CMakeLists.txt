# tidal-device-emulator: a Modbus breathing device for tests and for trying a configuration.
add_library(tidal_device_emulator STATIC faults.cpp)
target_include_directories(tidal_device_emulator PUBLIC ${PROJECT_SOURCE_DIR})

add_executable(tidal-device-emulator main.cpp)
target_link_libraries(tidal-device-emulator PRIVATE tidal_device_emulator tidal_spirometry_service tidal_program
                                                    PkgConfig::MODBUS CLI11::CLI11 fmt::fmt)
