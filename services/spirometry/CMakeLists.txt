# tidal-spirometry: a breathing device in, /breathing/surrogate out (README.md).
find_package(PkgConfig REQUIRED)
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET GLOBAL libmodbus)  # tools/device_emulator too
pkg_check_modules(TOMLPLUSPLUS REQUIRED IMPORTED_TARGET tomlplusplus)
pkg_check_modules(HIDAPI REQUIRED IMPORTED_TARGET hidapi-hidraw)
pkg_check_modules(V4L2 REQUIRED IMPORTED_TARGET libv4l2)

add_library(tidal_spirometry_service STATIC
  spirometry.cpp signal.cpp config.cpp
  devices/modbus.cpp devices/sim.cpp devices/file.cpp devices/hid.cpp devices/v4l2.cpp)
target_include_directories(tidal_spirometry_service PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tidal_spirometry_service
  PUBLIC tidal_bus tidal_msg fmt::fmt
  PRIVATE PkgConfig::MODBUS PkgConfig::TOMLPLUSPLUS PkgConfig::HIDAPI PkgConfig::V4L2)

add_executable(tidal-spirometry main.cpp)
target_link_libraries(tidal-spirometry PRIVATE tidal_spirometry_service tidal_program CLI11::CLI11 fmt::fmt)
