file(GLOB verb_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(tidal ${verb_sources})
target_link_libraries(tidal PRIVATE tidal_bus tidal_log tidal_msg tidal_recording tidal_motion tidal_registration tidal_volume tidal_program tidal_launch CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt)
target_compile_definitions(tidal PRIVATE TIDAL_VERSION="${PROJECT_VERSION}")  # tidal --version
install(TARGETS tidal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
