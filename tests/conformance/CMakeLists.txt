# Conformance of Tidal's CDR encoding against Foxglove's npm ROS 2 implementation, and of its
# MCAP logs against the MCAP specification's conformance records and @mcap/core (node_modules
# comes from scripts/install-deps.sh: `npm ci` here).

# Test-only messages that use every type and shape the generator knows, since the station's
# own messages use only some of them. The unit tests use them too.
add_library(tidal_test_msgs STATIC)
target_link_libraries(tidal_test_msgs PUBLIC tidal_msg)
file(GLOB test_msg_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/messages/*.msg)
tidal_add_messages(tidal_test_msgs
  PACKAGE tidal_test_msgs
  NAMESPACE tidal::msg::test
  INCLUDE_PREFIX test_msgs
  OUTPUT_ROOT ${CMAKE_CURRENT_BINARY_DIR}/generated
  MSG_FILES ${test_msg_files})

# A test helper, so it stays out of build/bin with the tools.
add_executable(cdr_vectors cdr_vectors.cpp)
target_include_directories(cdr_vectors PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(cdr_vectors PRIVATE tidal_test_msgs tidal_msg fmt::fmt)
set_target_properties(cdr_vectors PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})

find_program(NODE_EXECUTABLE NAMES node nodejs)
if(NOT NODE_EXECUTABLE)
  message(WARNING "node not found: the conformance tests will fail; run scripts/install-deps.sh")
endif()
add_test(NAME conformance.cdr
         COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cdr.mjs $<TARGET_FILE:cdr_vectors>)
set_tests_properties(conformance.cdr PROPERTIES LABELS conformance)

# MCAP: Tidal's writer and readers driven from the command line for the npm scripts.
add_executable(mcap_conformance mcap_conformance.cpp)
target_include_directories(mcap_conformance PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(mcap_conformance PRIVATE tidal_log tidal_test_msgs tidal_msg fmt::fmt)
set_target_properties(mcap_conformance PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# The specification's 416 conformance variants (copied into mcap/ with their licence).
add_test(NAME conformance.mcap.spec
         COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/mcap_spec.mjs
                 $<TARGET_FILE:mcap_conformance> ${CMAKE_CURRENT_SOURCE_DIR}/mcap
                 ${CMAKE_CURRENT_BINARY_DIR}/mcap_spec)
# Tidal's logs read by @mcap/core and decoded by @foxglove/rosmsg2-serialization, and
# @mcap/core's logs read by Tidal.
add_test(NAME conformance.mcap.interop
         COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/mcap_interop.mjs
                 $<TARGET_FILE:mcap_conformance> ${CMAKE_CURRENT_BINARY_DIR}/mcap_interop)
set_tests_properties(conformance.mcap.spec conformance.mcap.interop PROPERTIES LABELS conformance)
# `tidal log check` and `tidal log recover` on cut logs and on logs of writers killed with
# SIGKILL, their output read by @mcap/core.
add_test(NAME conformance.mcap.recover
         COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/mcap_recover.mjs $<TARGET_FILE:tidal>
                 $<TARGET_FILE:mcap_conformance> ${CMAKE_CURRENT_BINARY_DIR}/mcap_recover)
set_tests_properties(conformance.mcap.recover PROPERTIES LABELS conformance TIMEOUT 900)
# `tidal record` itself killed with SIGKILL at 24 random moments while `tidal topic pub`
# publishes: check refuses, recover's logs pass check and @mcap/core, at most 1 s lost.
add_test(NAME conformance.mcap.recorder_killed
         COMMAND ${NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/recorder_killed.mjs
                 $<TARGET_FILE:tidal> $<TARGET_FILE:mcap_conformance>
                 ${CMAKE_CURRENT_BINARY_DIR}/recorder_killed)
set_tests_properties(conformance.mcap.recorder_killed PROPERTIES LABELS conformance TIMEOUT 300)
