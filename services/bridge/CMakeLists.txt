# tidal-bridge: bus topics to DDS and back with ROS 2 naming (README.md), on Cyclone DDS; the
# ROS 2 type hashes take their SHA-256 from OpenSSL.
add_library(tidal_bridge_service STATIC bridge.cpp cdr_sertype.cpp config.cpp ros2_types.cpp)
tidal_include_root(tidal_bridge_service services/bridge)
target_link_libraries(tidal_bridge_service
  PUBLIC tidal_base tidal_bus tidal_msg tidal_config CycloneDDS::ddsc
  PRIVATE OpenSSL::Crypto fmt::fmt)

add_executable(tidal-bridge main.cpp)
target_link_libraries(tidal-bridge PRIVATE tidal_bridge_service tidal_program CLI11::CLI11 fmt::fmt)
install(TARGETS tidal-bridge RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
