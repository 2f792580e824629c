# tidal-haptics: a haptic device in, the needle's forces out at 1 kHz (README.md).
add_library(tidal_haptics_service STATIC
  haptics.cpp config.cpp backends.cpp devices/sim.cpp devices/topic.cpp devices/serial.cpp)
tidal_include_root(tidal_haptics_service services/haptics)
target_link_libraries(tidal_haptics_service
  PUBLIC tidal_base tidal_bus tidal_msg tidal_config tidal_haptic tidal_volume fmt::fmt)

add_executable(tidal-haptics main.cpp)
target_link_libraries(tidal-haptics PRIVATE tidal_haptics_service tidal_program CLI11::CLI11 fmt::fmt)
install(TARGETS tidal-haptics RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
