include(GoogleTest)

# Unit tests: one gtest binary over tests/unit/*.cpp (one file per library file tested). The
# files of parts this build leaves out are not built (docs/getting-started.md "Build options").
file(GLOB unit_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
set(unit_part_files
  DICOM volume_dicom.cpp
  HID spirometry_hidapi.cpp
  V4L2 spirometry_v4l2_camera.cpp
  GL render_camera.cpp
  GL render_transfer.cpp
  GL render_config.cpp
  GL render_reference.cpp
  GL render_skip_grid.cpp
  IGTL igtlink_messages.cpp
  IGTL igtlink_client.cpp
  IGTL igtlink_config.cpp
  DDS bridge_config.cpp
  DDS bridge_ros2_types.cpp
  DDS bridge_cdr_sertype.cpp)
while(unit_part_files)
  list(POP_FRONT unit_part_files part source)
  if(NOT TIDAL_HAVE_${part})
    list(REMOVE_ITEM unit_sources ${CMAKE_CURRENT_SOURCE_DIR}/unit/${source})
    message(STATUS "unit_tests: without tests/unit/${source} (TIDAL_${part} is not built)")
  endif()
endwhile()
add_executable(unit_tests ${unit_sources})
target_include_directories(unit_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(unit_tests PRIVATE seccomp tidal_base tidal_bus tidal_msg tidal_volume tidal_motion
                                         tidal_registration tidal_log tidal_recording tidal_config tidal_spirometer
                                         tidal_haptic tidal_launch tidal_hid tidal_spirometry_service tidal_haptics_service
                                         tidal_msggen_core tidal_test_msgs
                                         PkgConfig::ZSTD PkgConfig::LZ4
                                         GTest::gtest_main GTest::gmock)
if(TIDAL_HAVE_GL)
  target_link_libraries(unit_tests PRIVATE tidal_render_core)
endif()
if(TIDAL_HAVE_IGTL)
  target_link_libraries(unit_tests PRIVATE tidal_igtlink_service)
endif()
if(TIDAL_HAVE_DDS)
  target_link_libraries(unit_tests PRIVATE tidal_bridge_service)
endif()
tidal_part_definitions(unit_tests MODBUS HID V4L2 DICOM)  # for the tests of what a build lacks
gtest_discover_tests(unit_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)

add_subdirectory(integration)
add_subdirectory(e2e)            # the demo station run by tidal launch
add_subdirectory(conformance)
add_subdirectory(layering)       # a library or tool that includes what it must not fails
add_subdirectory(fuzz)           # libFuzzer targets, built with Clang only

# The haptic tick allocates nothing: its own binary, as it replaces the global operator new.
add_executable(haptics_allocation_tests allocation/haptics_tick.cpp)
# GCC sees free() meet operator new once the replacement is inlined: that is the point here.
target_compile_options(haptics_allocation_tests PRIVATE -Wno-mismatched-new-delete)
target_include_directories(haptics_allocation_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(haptics_allocation_tests PRIVATE tidal_haptics_service GTest::gtest_main fmt::fmt)
gtest_discover_tests(haptics_allocation_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
