include(GoogleTest)

# Unit tests: one gtest binary over tests/unit/*.cpp (one file per library file tested).
file(GLOB unit_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
add_executable(unit_tests ${unit_sources})
target_include_directories(unit_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(unit_tests PRIVATE seccomp tidal_bus tidal_msg tidal_volume tidal_motion tidal_registration tidal_log tidal_spirometry_service tidal_msggen_core tidal_test_msgs
                                         PkgConfig::ZSTD PkgConfig::LZ4
                                         GTest::gtest_main GTest::gmock)
gtest_discover_tests(unit_tests PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)

add_subdirectory(integration)
add_subdirectory(conformance)
add_subdirectory(fuzz)           # libFuzzer targets, built with Clang only
