# Benchmarks: plain programs that print tables. docs/performance.md says how to read them.

# bus_latency: Tidal's bus side by side with iceoryx (when installed) and a Unix socket pair.
add_executable(bus_latency
  bus_latency/main.cpp
  bus_latency/harness.cpp
  bus_latency/tidal_transport.cpp
  bus_latency/uds_transport.cpp)
target_link_libraries(bus_latency PRIVATE tidal_bus tidal_msg fmt::fmt)

if(TIDAL_HAVE_ICEORYX)  # TIDAL_PEERS
  message(STATUS "bus_latency: with iceoryx ${iceoryx_posh_VERSION}")
  target_sources(bus_latency PRIVATE bus_latency/iceoryx_transport.cpp)
  target_link_libraries(bus_latency PRIVATE iceoryx_posh::iceoryx_posh)
  target_compile_definitions(bus_latency PRIVATE TIDAL_BENCH_ICEORYX=1)
  set(bus_latency_iceoryx ON)
else()
  message(STATUS "bus_latency: without iceoryx (TIDAL_PEERS); it will have no iceoryx rows")
  set(bus_latency_iceoryx OFF)
endif()

# Smoke test: `--quick --json` runs, every line is a row with the documented keys and sane
# statistics, and every transport, payload and mode is there. Timings are not checked.
add_test(NAME bench.bus_latency.rows
         COMMAND ${CMAKE_COMMAND} -DBENCH=$<TARGET_FILE:bus_latency>
                 -DEXPECT_ICEORYX=${bus_latency_iceoryx}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/bus_latency/check_rows.cmake)
# Alone: it measures, and RouDi is one per machine.
set_tests_properties(bench.bus_latency.rows PROPERTIES LABELS bench RUN_SERIAL TRUE TIMEOUT 180)

# model_eval: the motion model's evaluation next to memcpy of the same bytes, 1 and 2 threads.
add_executable(model_eval model_eval/main.cpp)
target_link_libraries(model_eval PRIVATE tidal_motion fmt::fmt)
# Smoke test: `--quick --json` runs and prints rows with the documented keys; no timing is checked.
add_test(NAME bench.model_eval.rows COMMAND model_eval --quick --json)
set_tests_properties(bench.model_eval.rows PROPERTIES LABELS bench RUN_SERIAL TRUE TIMEOUT 120
                     PASS_REGULAR_EXPRESSION "\"grid\":128,\"threads\":2,\"eval_ms\":[0-9.]+,\"memcpy_ms\":[0-9.]+,\"bandwidth_ratio\":[0-9.]+")

# surrogate_to_field: surrogate publish → tidal-model's field published → a third process holds it.
add_executable(surrogate_to_field surrogate_to_field/main.cpp)
target_link_libraries(surrogate_to_field PRIVATE tidal_bus tidal_msg tidal_motion tidal_volume fmt::fmt)
add_dependencies(surrogate_to_field tidal-model)  # it runs build/bin/tidal-model
# Smoke test: a short run at 64³ prints a row with the documented keys; no timing is checked.
add_test(NAME bench.surrogate_to_field.rows COMMAND surrogate_to_field --json --samples 20 --grid 64)
set_tests_properties(bench.surrogate_to_field.rows PROPERTIES LABELS bench RUN_SERIAL TRUE TIMEOUT 120
                     PASS_REGULAR_EXPRESSION "\"grid\":64,\"p50_ms\":[0-9.]+,\"p99_ms\":[0-9.]+")

# registration_bench: Tidal's registration beside elastix and plastimatch on the phantom pair.
add_executable(registration_bench registration/main.cpp)
target_link_libraries(registration_bench PRIVATE tidal_registration tidal_motion tidal_volume fmt::fmt)
# The peers' parameter files are read from the source tree, where a lab edits them.
target_compile_definitions(registration_bench PRIVATE
  TIDAL_BENCH_REGISTRATION_DIR="${CMAKE_CURRENT_SOURCE_DIR}/registration")
# The peers the configuration found (TIDAL_PEERS) are the ones the smoke test runs.
set(registration_bench_tools tidal)
if(TIDAL_HAVE_ELASTIX)
  list(APPEND registration_bench_tools elastix)
endif()
if(TIDAL_HAVE_PLASTIMATCH)
  list(APPEND registration_bench_tools plastimatch)
endif()
list(JOIN registration_bench_tools "," registration_bench_tools)
# Smoke test: `--quick --json` (a 32³ pair, peers at few iterations) prints every row with the
# documented keys and finite numbers; values and timings are not checked.
add_test(NAME bench.registration.rows
         COMMAND ${CMAKE_COMMAND} -DBENCH=$<TARGET_FILE:registration_bench>
                 -DTOOLS=${registration_bench_tools}
                 -DEXPECT_ELASTIX=${TIDAL_HAVE_ELASTIX}
                 -DEXPECT_PLASTIMATCH=${TIDAL_HAVE_PLASTIMATCH}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/registration/check_rows.cmake)
set_tests_properties(bench.registration.rows PROPERTIES LABELS bench RUN_SERIAL TRUE TIMEOUT 120)
