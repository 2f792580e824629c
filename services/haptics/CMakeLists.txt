# tidal-haptics: a haptic device in, the needle's forces out at 1 kHz (README.md). The backends
# that need a library are built when it is (TIDAL_HID, TIDAL_SPACENAV: backends.cpp).
add_library(tidal_haptics_service STATIC
  haptics.cpp config.cpp backends.cpp
  devices/sim.cpp devices/topic.cpp devices/serial.cpp devices/hid.cpp devices/spacenav.cpp)
tidal_include_root(tidal_haptics_service services/haptics)
target_link_libraries(tidal_haptics_service
  PUBLIC tidal_base tidal_bus tidal_msg tidal_config tidal_haptic tidal_hid tidal_volume fmt::fmt)
tidal_part_definitions(tidal_haptics_service HID SPACENAV)
if(TIDAL_HAVE_HID)
  target_sources(tidal_haptics_service PRIVATE devices/hidapi.cpp)
endif()
if(TIDAL_HAVE_SPACENAV)
  target_sources(tidal_haptics_service PRIVATE devices/libspnav.cpp)
  target_include_directories(tidal_haptics_service PRIVATE ${TIDAL_SPNAV_INCLUDE})
  target_link_libraries(tidal_haptics_service PRIVATE ${TIDAL_SPNAV_LIBRARY} X11::X11)
endif()

add_executable(tidal-haptics main.cpp)
target_link_libraries(tidal-haptics PRIVATE tidal_haptics_service tidal_program CLI11::CLI11 fmt::fmt)
install(TARGETS tidal-haptics RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
