# tidal-spirometry: a breathing device in, /breathing/surrogate out (README.md). The backends
# that need a library are built when it is (TIDAL_MODBUS, TIDAL_HID, TIDAL_V4L2: backends.cpp).
add_library(tidal_spirometry_service STATIC
  spirometry.cpp signal.cpp config.cpp backends.cpp
  devices/sim.cpp devices/file.cpp devices/hid.cpp devices/v4l2.cpp)
tidal_include_root(tidal_spirometry_service services/spirometry)
target_link_libraries(tidal_spirometry_service
  PUBLIC tidal_base tidal_bus tidal_msg tidal_config tidal_spirometer tidal_hid fmt::fmt)
tidal_part_definitions(tidal_spirometry_service MODBUS HID V4L2)
if(TIDAL_HAVE_MODBUS)
  target_sources(tidal_spirometry_service PRIVATE devices/modbus.cpp)
  target_link_libraries(tidal_spirometry_service PRIVATE PkgConfig::MODBUS)
endif()
if(TIDAL_HAVE_HID)
  target_sources(tidal_spirometry_service PRIVATE devices/hidapi.cpp)
endif()
if(TIDAL_HAVE_V4L2)
  target_sources(tidal_spirometry_service PRIVATE devices/v4l2_camera.cpp)
  target_link_libraries(tidal_spirometry_service PRIVATE PkgConfig::V4L2)
endif()

add_executable(tidal-spirometry main.cpp)
target_link_libraries(tidal-spirometry PRIVATE tidal_spirometry_service tidal_program CLI11::CLI11 fmt::fmt)
install(TARGETS tidal-spirometry RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
