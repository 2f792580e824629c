# End-to-end tests: the demo station (launch/stations/demo.toml) run by `tidal launch` with real
# processes on a private domain. Its model is built once into e2e-data by the station's tasks
# (32³, about 15 s) and kept; the tests run one at a time (they share that folder, and respawn
# times mean more on a quiet machine).
set(e2e_runs TIDAL_EXE=tidal TIDAL_MODEL_EXE=tidal-model TIDAL_SPIROMETRY_EXE=tidal-spirometry
             TIDAL_HAPTICS_EXE=tidal-haptics)
if(TIDAL_HAVE_MODBUS)
  list(APPEND e2e_runs TIDAL_EMULATOR_EXE=tidal-device-emulator)
  add_executable(e2e_tests station.cpp)
  target_include_directories(e2e_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(e2e_tests PRIVATE tidal_bus tidal_msg GTest::gtest_main fmt::fmt)
  target_compile_definitions(e2e_tests PRIVATE TIDAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             TIDAL_E2E_DATA="${CMAKE_CURRENT_BINARY_DIR}/e2e-data")
  if(TIDAL_HAVE_GL)  # the demo station's tidal-render (offscreen, EGL), in every test
    list(APPEND e2e_runs TIDAL_RENDER_EXE=tidal-render)
    target_compile_definitions(e2e_tests PRIVATE TIDAL_E2E_RENDER=1)
  endif()
  foreach(run IN LISTS e2e_runs)
    string(REPLACE "=" ";" pair ${run})
    list(GET pair 0 macro)
    list(GET pair 1 target)
    target_compile_definitions(e2e_tests PRIVATE ${macro}="$<TARGET_FILE:${target}>")
    add_dependencies(e2e_tests ${target})
  endforeach()
  gtest_discover_tests(e2e_tests PROPERTIES LABELS e2e RUN_SERIAL TRUE TIMEOUT 300
                       DISCOVERY_TIMEOUT 60)
else()
  message(STATUS "e2e_tests: not built (the demo station's spirometer emulator needs TIDAL_MODBUS)")
endif()
