# Benchmarks: plain programs that print tables. docs/performance.md says how to read them.
include(GoogleTest)

# tidal_bench_rows_test(<name> <target> ARGS … KEYS … [OTHER_KEYS …] [POSITIVE …] [ORDERED …]
#                       [NUMBER_WHEN …] ROW_ID … ROWS … TIMEOUT <s>)
# The smoke test bench.<name>.rows: check_rows.cmake runs the target with ARGS and passes only
# on exit 0 with exactly the rows ROWS, each with exactly the keys KEYS and sane values.
function(tidal_bench_rows_test name target)
  cmake_parse_arguments(PARSE_ARGV 2 arg "" "TIMEOUT"
                        "ARGS;KEYS;OTHER_KEYS;POSITIVE;ORDERED;NUMBER_WHEN;ROW_ID;ROWS")
  set(defines "")
  foreach(list IN ITEMS ARGS KEYS OTHER_KEYS POSITIVE ORDERED NUMBER_WHEN ROW_ID ROWS)
    list(JOIN arg_${list} " " joined)  # ctest splits a `;`: the script splits at spaces
    list(APPEND defines "-D${list}=${joined}")
  endforeach()
  add_test(NAME bench.${name}.rows
           COMMAND ${CMAKE_COMMAND} -DBENCH=$<TARGET_FILE:${target}> ${defines}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/check_rows.cmake)
  # Alone: it measures (and RouDi is one per machine).
  set_tests_properties(bench.${name}.rows PROPERTIES LABELS bench RUN_SERIAL TRUE
                       TIMEOUT ${arg_TIMEOUT})
endfunction()

# bus_latency: Tidal's bus side by side with iceoryx (when installed) and a Unix socket pair.
add_executable(bus_latency
  bus_latency/main.cpp
  bus_latency/harness.cpp
  bus_latency/tidal_transport.cpp
  bus_latency/uds_transport.cpp)
target_link_libraries(bus_latency PRIVATE tidal_bus tidal_msg tidal_base fmt::fmt)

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

# Smoke test: `--quick --json` exits 0 with one row per transport, payload and mode, p50 ≤ p99
# ≤ max, msgs/s measured for 64 B only. Timings are not checked.
set(bus_latency_rows "")
foreach(transport IN ITEMS tidal uds iceoryx)
  if(transport STREQUAL "iceoryx" AND NOT bus_latency_iceoryx)
    continue()
  endif()
  foreach(payload IN ITEMS 64 1048576 25165824 201326592)
    foreach(mode IN ITEMS event poll)
      list(APPEND bus_latency_rows ${transport}/${payload}/${mode})
    endforeach()
  endforeach()
endforeach()
tidal_bench_rows_test(bus_latency bus_latency
  ARGS --quick --json
  KEYS transport:STRING payload_bytes:NUMBER mode:STRING p50_us:NUMBER p99_us:NUMBER
       max_us:NUMBER msgs_per_s:NUMBER|NULL send_p50_ns:NUMBER send_p99_ns:NUMBER
  POSITIVE p50_us msgs_per_s send_p50_ns
  ORDERED p50_us,p99_us,max_us send_p50_ns,send_p99_ns
  NUMBER_WHEN msgs_per_s@payload_bytes=64
  ROW_ID transport payload_bytes mode
  ROWS ${bus_latency_rows}
  TIMEOUT 180)

# model_eval: the motion model's evaluation next to a streaming kernel (read 3, write 1) and
# memcpy of the same bytes, 1 and 2 threads.
add_executable(model_eval model_eval/main.cpp)
target_link_libraries(model_eval PRIVATE tidal_motion fmt::fmt)
# Smoke test: `--quick --json` exits 0 with a row per grid and thread count; no timing is checked.
tidal_bench_rows_test(model_eval model_eval
  ARGS --quick --json
  KEYS grid:NUMBER threads:NUMBER eval_ms:NUMBER stream_ms:NUMBER memcpy_ms:NUMBER
       stream_ratio:NUMBER bandwidth_ratio:NUMBER bytes:NUMBER eval_gb_s:NUMBER
       stream_gb_s:NUMBER memcpy_gb_s:NUMBER
  POSITIVE eval_ms stream_ms memcpy_ms stream_ratio bandwidth_ratio bytes eval_gb_s stream_gb_s
           memcpy_gb_s
  ROW_ID grid threads
  ROWS 64/1 64/2 128/1 128/2
  TIMEOUT 120)

# surrogate_to_field: surrogate publish → tidal-model's field published → a third process holds it.
add_executable(surrogate_to_field surrogate_to_field/main.cpp)
target_link_libraries(surrogate_to_field PRIVATE tidal_bus tidal_msg tidal_motion tidal_volume
                                                 tidal_base fmt::fmt)
add_dependencies(surrogate_to_field tidal-model)  # it runs build/bin/tidal-model
# Smoke test: a short run at 64³, normal scheduling (no SCHED_FIFO on a shared machine), exits 0
# with the station's row and the floor's, p50 ≤ p99 ≤ max; no timing is checked.
tidal_bench_rows_test(surrogate_to_field surrogate_to_field
  ARGS --json --samples 20 --grid 64 --scheduling normal
  KEYS grid:NUMBER p50_ms:NUMBER p99_ms:NUMBER scheduling:STRING path:STRING
       publish_p50_ms:NUMBER publish_p99_ms:NUMBER max_ms:NUMBER
  POSITIVE p50_ms publish_p50_ms
  ORDERED p50_ms,p99_ms,max_ms publish_p50_ms,publish_p99_ms
  ROW_ID grid scheduling path
  ROWS 64/normal/station 64/normal/evaluation_alone
  TIMEOUT 120)

# recorder_bench: the recorder's throughput beside raw writes to the same file system, drops of
# small topics while fields flow, and `tidal play`'s lateness beside a bare clock_nanosleep loop.
add_executable(recorder_bench recorder/main.cpp)
target_link_libraries(recorder_bench PRIVATE tidal_recording tidal_log tidal_bus tidal_msg
                                             tidal_base fmt::fmt)
add_dependencies(recorder_bench tidal)  # the playback row runs build/bin/tidal play
# Smoke test: `--quick --json` exits 0 with every row of both shapes, p50 ≤ p99 ≤ max; no
# timing or drop count is checked.
tidal_bench_rows_test(recorder recorder_bench
  ARGS --quick --json
  KEYS case:STRING msgs_per_s:NUMBER mb_per_s:NUMBER|NULL raw_mb_per_s:NUMBER|NULL
       dropped:NUMBER
  OTHER_KEYS case:STRING p50_ms:NUMBER p99_ms:NUMBER max_ms:NUMBER
  POSITIVE msgs_per_s raw_mb_per_s max_ms
  ORDERED p50_ms,p99_ms,max_ms
  ROW_ID case
  ROWS small small_zstd 1MiB 24MiB all:1kHz all:50Hz all:field digest:1kHz digest:50Hz
       digest:field playback playback_floor
  TIMEOUT 120)

# registration_bench: Tidal's registration beside elastix and plastimatch on the phantom pair.
add_executable(registration_bench registration/main.cpp)
target_link_libraries(registration_bench PRIVATE tidal_registration tidal_motion tidal_volume fmt::fmt)
add_dependencies(registration_bench tidal)  # Tidal's rows run build/bin/tidal register
# The peers' parameter files are read from the source tree, where a lab edits them.
target_compile_definitions(registration_bench PRIVATE
  TIDAL_BENCH_REGISTRATION_DIR="${CMAKE_CURRENT_SOURCE_DIR}/registration")
# Smoke test: `--quick --json` (a 32³ pair, peers at few iterations) exits 0 with every row
# of the tools installed here, each tool's field closer to the truth than no motion at all and
# lowering the SSD; accuracy beyond that and timings are not checked.
set(registration_bench_tools tidal-diffusive)
if(TIDAL_HAVE_ELASTIX)  # TIDAL_PEERS
  list(APPEND registration_bench_tools elastix)
endif()
if(TIDAL_HAVE_PLASTIMATCH)
  list(APPEND registration_bench_tools plastimatch)
endif()
set(registration_bench_rows tidal-sliding/body+cavity/32)
foreach(tool IN LISTS registration_bench_tools)
  list(APPEND registration_bench_rows ${tool}/none/32 ${tool}/body/32)
endforeach()
tidal_bench_rows_test(registration registration_bench
  ARGS --quick --json
  KEYS tool:STRING labels:STRING grid:NUMBER threads:NUMBER seconds:NUMBER mean_mm:NUMBER
       p95_mm:NUMBER min_jacobian:NUMBER lungs_mean_mm:NUMBER lungs_p95_mm:NUMBER
       liver_mean_mm:NUMBER liver_p95_mm:NUMBER body_mean_mm:NUMBER pleura_mean_mm:NUMBER|NULL
       folded_voxels:NUMBER motion_mm:NUMBER ssd_before:NUMBER ssd_after:NUMBER
  POSITIVE seconds mean_mm motion_mm ssd_after
  ORDERED mean_mm,p95_mm mean_mm,motion_mm ssd_after,ssd_before
  ROW_ID tool labels grid
  ROWS ${registration_bench_rows}
  TIMEOUT 300)

# render_bench: tidal-render's ray caster on llvmpipe or a GPU (TIDAL_GL).
if(TIDAL_HAVE_GL)
  add_executable(render_bench render/main.cpp)
  target_link_libraries(render_bench PRIVATE tidal_render_gl tidal_motion fmt::fmt)
  set(render_rows "")
  foreach(stereo IN ITEMS OFF ON)
    foreach(bent IN ITEMS ON OFF)
      foreach(skipping IN ITEMS ON OFF)
        list(APPEND render_rows 128/128/${stereo}/${bent}/${skipping})
      endforeach()
    endforeach()
  endforeach()
  tidal_bench_rows_test(render render_bench
    ARGS --quick --json
    KEYS width:NUMBER height:NUMBER stereo:BOOLEAN bent:BOOLEAN skipping:BOOLEAN fps:NUMBER
         best_fps:NUMBER eye_ms:NUMBER
    POSITIVE fps best_fps eye_ms
    ORDERED fps,best_fps
    ROW_ID width height stereo bent skipping
    ROWS ${render_rows}
    TIMEOUT 300)
endif()

# haptic_loop: tidal-haptics' 1 kHz loop alone, with tidal-model's fields and with the station
# (spirometry, model, recorder, renderer), at normal priority and SCHED_FIFO, beside a bare loop
# with the same sleep (and spin) measured in the same seconds.
add_executable(haptic_loop haptic_loop/main.cpp)
target_include_directories(haptic_loop PRIVATE ${PROJECT_SOURCE_DIR}/tests)  # support/child_process.hpp
target_link_libraries(haptic_loop PRIVATE tidal_bus tidal_msg tidal_motion tidal_volume tidal_base
                                          fmt::fmt)
add_dependencies(haptic_loop tidal-haptics tidal-model tidal-spirometry tidal)  # it runs them
if(TARGET tidal-render)
  add_dependencies(haptic_loop tidal-render)  # in the station rows
endif()
# Smoke test: a short run on a 32³ patient at normal scheduling (no SCHED_FIFO on a shared
# machine), spinning the last 200 µs, exits 0 with both loops' rows for every load, p50 ≤ p99 ≤ p99.9 ≤ max; no timing is
# checked.
tidal_bench_rows_test(haptic_loop haptic_loop
  ARGS --json --seconds 2 --grid 32 --scheduling normal --spin-us 200
  KEYS case:STRING scheduling:STRING spin_us:NUMBER loop:STRING ticks:NUMBER period_p50_us:NUMBER
       period_p99_us:NUMBER period_p999_us:NUMBER period_max_us:NUMBER over_2ms_percent:NUMBER
       compute_p99_us:NUMBER|NULL fields_per_s:NUMBER
  POSITIVE ticks period_p50_us
  ORDERED period_p50_us,period_p99_us,period_p999_us,period_max_us
  NUMBER_WHEN compute_p99_us@loop=haptics
  ROW_ID case scheduling loop
  ROWS alone/normal/haptics alone/normal/floor model/normal/haptics model/normal/floor
       station/normal/haptics station/normal/floor
  TIMEOUT 180)

# bridge_bench: bus → tidal-bridge → DDS → tidal-bridge → bus across two network namespaces,
# beside a plain Cyclone writer and reader in the same run, and each half alone (TIDAL_DDS).
if(TIDAL_HAVE_DDS)
  add_executable(bridge_bench bridge/main.cpp)
  target_include_directories(bridge_bench PRIVATE ${PROJECT_SOURCE_DIR}/tests)  # support/child_process.hpp
  target_link_libraries(bridge_bench PRIVATE tidal_bridge_service tidal_bus tidal_msg tidal_base
                                             fmt::fmt)
  target_compile_definitions(bridge_bench PRIVATE TIDAL_BRIDGE_EXE="$<TARGET_FILE:tidal-bridge>")
  add_dependencies(bridge_bench tidal-bridge)  # it runs build/bin/tidal-bridge
  # Smoke test: `--quick --json` exits 0 with the four paths' rows, p50 ≤ p99 ≤ max; no timing is
  # checked.
  tidal_bench_rows_test(bridge bridge_bench
    ARGS --quick --json
    KEYS path:STRING hosts:STRING scheduling:STRING samples:NUMBER p50_us:NUMBER p99_us:NUMBER
         max_us:NUMBER
    POSITIVE samples p50_us
    ORDERED p50_us,p99_us,max_us
    ROW_ID path
    ROWS cyclone bridge_out bridge_in bridges
    TIMEOUT 180)
endif()
