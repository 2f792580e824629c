# Integration tests: real processes on a private TIDAL_DOMAIN.
add_executable(bus_peer bus_peer.cpp)
target_link_libraries(bus_peer PRIVATE tidal_bus tidal_msg)
set_target_properties(bus_peer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

add_executable(integration_tests bus_processes.cpp)
target_include_directories(integration_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(integration_tests PRIVATE TIDAL_BUS_PEER="$<TARGET_FILE:bus_peer>")
target_link_libraries(integration_tests PRIVATE tidal_bus tidal_msg GTest::gtest_main)
add_dependencies(integration_tests bus_peer)
gtest_discover_tests(integration_tests PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)

# `tidal phantom`: the folder layout, read back with Tidal's readers.
add_executable(phantom_tool_tests tidal_phantom.cpp)
target_include_directories(phantom_tool_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(phantom_tool_tests PRIVATE TIDAL_EXE="$<TARGET_FILE:tidal>")
target_link_libraries(phantom_tool_tests PRIVATE tidal_motion tidal_volume GTest::gtest_main
                                                 nlohmann_json::nlohmann_json)
add_dependencies(phantom_tool_tests tidal)
gtest_discover_tests(phantom_tool_tests PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)

add_executable(tool_tests tidal_topic.cpp)
target_include_directories(tool_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(tool_tests PRIVATE TIDAL_EXE="$<TARGET_FILE:tidal>")
target_link_libraries(tool_tests PRIVATE tidal_bus tidal_msg GTest::gtest_main nlohmann_json::nlohmann_json)
add_dependencies(tool_tests tidal)
gtest_discover_tests(tool_tests PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)

# The motion verbs (model, warp, field) on small volumes in a private folder.
add_executable(motion_tool_tests tidal_motion.cpp)
target_include_directories(motion_tool_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(motion_tool_tests PRIVATE TIDAL_EXE="$<TARGET_FILE:tidal>")
target_link_libraries(motion_tool_tests PRIVATE tidal_volume GTest::gtest_main nlohmann_json::nlohmann_json fmt::fmt)
add_dependencies(motion_tool_tests tidal)
gtest_discover_tests(motion_tool_tests PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)

# Volume files against plastimatch and DCMTK, and `tidal import dicom`.
add_executable(volume_peer_tests volume_peers.cpp)
target_include_directories(volume_peer_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(volume_peer_tests PRIVATE TIDAL_EXE="$<TARGET_FILE:tidal>")
target_link_libraries(volume_peer_tests PRIVATE tidal_volume GTest::gtest_main fmt::fmt)
add_dependencies(volume_peer_tests tidal)
gtest_discover_tests(volume_peer_tests PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)

# tidal-model (services/model) as a real process, and its library.
add_executable(model_service_tests model_service.cpp)
target_include_directories(model_service_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(model_service_tests PRIVATE TIDAL_MODEL_EXE="$<TARGET_FILE:tidal-model>")
target_link_libraries(model_service_tests PRIVATE tidal_model_service GTest::gtest_main fmt::fmt)
add_dependencies(model_service_tests tidal-model)
gtest_discover_tests(model_service_tests PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)

# `tidal register` on two small images in a private folder.
add_executable(register_tool_tests tidal_register.cpp)
target_include_directories(register_tool_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(register_tool_tests PRIVATE TIDAL_EXE="$<TARGET_FILE:tidal>")
target_link_libraries(register_tool_tests PRIVATE tidal_volume GTest::gtest_main nlohmann_json::nlohmann_json)
add_dependencies(register_tool_tests tidal)
gtest_discover_tests(register_tool_tests PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)
