# Integration tests: real processes on a private TIDAL_DOMAIN or in a private folder.

# tidal_integration_test(<name> <source> LIBS <libs>... RUNS <MACRO>=<target>... [ALONE])
# One gtest binary; each RUNS entry puts the path of an executable it starts in a macro
# (TIDAL_EXE for `tidal`, ...) and builds that executable first. ALONE: its tests run with no
# other test beside them (closed loops in real time, which a second test's load disturbs).
function(tidal_integration_test name source)
  cmake_parse_arguments(PARSE_ARGV 2 arg "ALONE" "" "LIBS;RUNS")
  add_executable(${name} ${source})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE ${arg_LIBS} GTest::gtest_main fmt::fmt)
  foreach(run IN LISTS arg_RUNS)
    string(REPLACE "=" ";" pair ${run})
    list(GET pair 0 macro)
    list(GET pair 1 target)
    target_compile_definitions(${name} PRIVATE ${macro}="$<TARGET_FILE:${target}>")
    add_dependencies(${name} ${target})
  endforeach()
  set(alone "")
  if(arg_ALONE)
    set(alone RUN_SERIAL TRUE)
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS integration ${alone} DISCOVERY_TIMEOUT 60)
endfunction()

# A bus peer for the multi-process bus tests: one role per invocation.
add_executable(bus_peer bus_peer.cpp)
target_link_libraries(bus_peer PRIVATE tidal_bus tidal_msg)
set_target_properties(bus_peer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

# The bus across processes: order, missed counts, crashes, takeover, refusals.
tidal_integration_test(integration_tests bus_processes.cpp
  LIBS tidal_bus tidal_msg RUNS TIDAL_BUS_PEER=bus_peer)
# `tidal topic` and `tidal doctor`.
tidal_integration_test(tool_tests tidal_topic.cpp
  LIBS tidal_bus tidal_msg nlohmann_json::nlohmann_json RUNS TIDAL_EXE=tidal)
# `tidal phantom`: the folder layout, read back with Tidal's readers.
tidal_integration_test(phantom_tool_tests tidal_phantom.cpp
  LIBS tidal_motion tidal_volume nlohmann_json::nlohmann_json RUNS TIDAL_EXE=tidal)
# `tidal eval landmarks`: DIR-Lab and elastix files, hand-computed TRE, the phantom's landmarks.
tidal_integration_test(eval_tool_tests tidal_eval.cpp
  LIBS tidal_volume nlohmann_json::nlohmann_json RUNS TIDAL_EXE=tidal)
# The motion verbs (model, warp, field) on small volumes, and against plastimatch (TIDAL_PEERS).
tidal_integration_test(motion_tool_tests tidal_motion.cpp
  LIBS tidal_volume nlohmann_json::nlohmann_json RUNS TIDAL_EXE=tidal)
if(TIDAL_HAVE_PLASTIMATCH)
  target_compile_definitions(motion_tool_tests PRIVATE TIDAL_HAVE_PLASTIMATCH=1)
endif()
# Volume files against plastimatch and DCMTK, and `tidal import dicom`.
if(TIDAL_HAVE_DICOM AND TIDAL_HAVE_PLASTIMATCH AND TIDAL_HAVE_DCMTK)
  tidal_integration_test(volume_peer_tests volume_peers.cpp LIBS tidal_volume RUNS TIDAL_EXE=tidal)
else()
  message(STATUS "volume_peer_tests: not built (needs TIDAL_DICOM, plastimatch and DCMTK)")
endif()
# tidal-model (services/model) as a real process, and its library.
tidal_integration_test(model_service_tests model_service.cpp
  LIBS tidal_model_service RUNS TIDAL_MODEL_EXE=tidal-model TIDAL_EXE=tidal)
# `tidal register` on two small images.
tidal_integration_test(register_tool_tests tidal_register.cpp
  LIBS tidal_volume nlohmann_json::nlohmann_json RUNS TIDAL_EXE=tidal)
# tidal-device-emulator → tidal-spirometry → tidal-model → a reader, over Modbus RTU and TCP,
# with faults (TIDAL_MODBUS: the emulator), and with the sim and file backends.
set(spirometry_runs TIDAL_SPIROMETRY_EXE=tidal-spirometry TIDAL_MODEL_EXE=tidal-model)
if(TIDAL_HAVE_MODBUS)
  list(APPEND spirometry_runs TIDAL_EMULATOR_EXE=tidal-device-emulator)
endif()
tidal_integration_test(spirometry_tests spirometry_chain.cpp
  LIBS tidal_spirometry_service tidal_volume RUNS ${spirometry_runs})
# `tidal model build | transfer | eval` on small phantoms.
tidal_integration_test(model_tool_tests tidal_model.cpp
  LIBS tidal_volume nlohmann_json::nlohmann_json RUNS TIDAL_EXE=tidal)
# `tidal record` and `tidal play` with tidal-spirometry (sim) and tidal-model: deterministic
# replay, missed counts, no loss while fields flow (TIDAL_RECORD_SOAK_S seconds, default 10).
tidal_integration_test(record_tool_tests tidal_record.cpp
  LIBS tidal_log tidal_volume tidal_bus tidal_msg
  RUNS TIDAL_EXE=tidal TIDAL_MODEL_EXE=tidal-model TIDAL_SPIROMETRY_EXE=tidal-spirometry)
# `tidal play` on logs the test writes: --remap, --loop, --clock, --end, --paused and the keys.
tidal_integration_test(play_tool_tests tidal_play.cpp
  LIBS tidal_log tidal_bus tidal_msg RUNS TIDAL_EXE=tidal)
# `tidal log info | check | recover | cat`, and each given bad files.
tidal_integration_test(log_tool_tests tidal_log.cpp
  LIBS tidal_log tidal_msg nlohmann_json::nlohmann_json RUNS TIDAL_EXE=tidal)
# tidal-haptics (services/haptics) as a real process: the scripted hand into the phantom's
# liver on fields this test publishes, and on a real tidal-model stopped and killed; the
# serial backend over a pty with the emulator (TIDAL_MODBUS builds it).
set(haptics_runs TIDAL_HAPTICS_EXE=tidal-haptics TIDAL_MODEL_EXE=tidal-model)
if(TIDAL_HAVE_MODBUS)
  list(APPEND haptics_runs TIDAL_EMULATOR_EXE=tidal-device-emulator)
endif()
tidal_integration_test(haptics_tests haptics_loop.cpp
  LIBS tidal_haptic tidal_motion tidal_volume tidal_bus tidal_msg RUNS ${haptics_runs} ALONE)
# tidal-render's GPU renderer on EGL surfaceless (Mesa llvmpipe here): against the CPU
# reference, the probe of x + u(x), skipping, breathing, the needle, parallax (TIDAL_GL).
if(TIDAL_HAVE_GL)
  tidal_integration_test(render_gpu_tests render_gpu.cpp LIBS tidal_render_gl tidal_motion)
endif()
# tidal-render as a real process: frames, /render/stats against tidal-haptics, the HUD, errors.
if(TIDAL_HAVE_GL)
  tidal_integration_test(render_service_tests render_service.cpp
    LIBS tidal_bus tidal_msg tidal_volume tidal_motion
    RUNS TIDAL_RENDER_EXE=tidal-render TIDAL_HAPTICS_EXE=tidal-haptics)
endif()
# tidal-igtlink as a real process with libopenigtlink clients over TCP: the needle at 50 Hz or
# more with the values published, garbage and unknown types, a client that never reads (TIDAL_IGTL).
if(TIDAL_HAVE_IGTL)
  tidal_integration_test(igtlink_tests igtlink_server.cpp
    LIBS tidal_bus tidal_msg TidalOpenIGTLink Threads::Threads RUNS TIDAL_IGTLINK_EXE=tidal-igtlink)
endif()

# tidal-bridge (TIDAL_DDS) across network namespaces: a plain Cyclone DDS reader set up as
# ROS 2 sets one up (dds/ros2_reader.cpp, its types from dds/tidal_msgs.idl by Cyclone's idlc).
if(TIDAL_HAVE_DDS)
  enable_language(C)  # idlc writes C
  idlc_generate(TARGET tidal_test_idl FILES ${CMAKE_CURRENT_SOURCE_DIR}/dds/tidal_msgs.idl
                NO_TYPE_INFO DEFAULT_EXTENSIBILITY final)
  add_executable(ros2_reader dds/ros2_reader.cpp)
  target_link_libraries(ros2_reader PRIVATE tidal_test_idl CycloneDDS::ddsc nlohmann_json::nlohmann_json)
  set_target_properties(ros2_reader PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  # Two hosts in namespaces: every surrogate sample to the plain reader and to host B's model
  # (fields bit for bit), discovery, the latched info, kill -9 and link down, 5 % loss, loops.
  tidal_integration_test(bridge_host_tests bridge_hosts.cpp
    LIBS tidal_bridge_service tidal_log tidal_volume tidal_bus tidal_msg nlohmann_json::nlohmann_json
    RUNS TIDAL_EXE=tidal TIDAL_MODEL_EXE=tidal-model TIDAL_SPIROMETRY_EXE=tidal-spirometry
         TIDAL_BRIDGE_EXE=tidal-bridge TIDAL_ROS2_READER_EXE=ros2_reader ALONE)
  find_program(NODE_EXECUTABLE NAMES node nodejs)
  target_compile_definitions(bridge_host_tests PRIVATE
    TIDAL_NODE_EXE="${NODE_EXECUTABLE}"
    TIDAL_DDS_SAMPLES_MJS="${PROJECT_SOURCE_DIR}/tests/conformance/dds_samples.mjs")
endif()
