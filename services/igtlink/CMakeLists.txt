# tidal-igtlink: the needle and the breathing to 3D Slicer over OpenIGTLink (README.md); built
# when TIDAL_IGTL finds libopenigtlink.
add_library(tidal_igtlink_service STATIC igtlink.cpp client.cpp messages.cpp config.cpp)
tidal_include_root(tidal_igtlink_service services/igtlink)
target_link_libraries(tidal_igtlink_service
  PUBLIC tidal_base tidal_bus tidal_msg tidal_config TidalOpenIGTLink fmt::fmt)

add_executable(tidal-igtlink main.cpp)
target_link_libraries(tidal-igtlink PRIVATE tidal_igtlink_service tidal_program CLI11::CLI11 fmt::fmt)
install(TARGETS tidal-igtlink RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
