# tidal-model: surrogate samples in, motion fields out (README.md).
add_library(tidal_model_service STATIC model_service.cpp)
tidal_include_root(tidal_model_service services/model)
target_link_libraries(tidal_model_service PUBLIC tidal_base tidal_bus tidal_msg tidal_motion tidal_volume fmt::fmt)

add_executable(tidal-model main.cpp)
target_link_libraries(tidal-model PRIVATE tidal_model_service tidal_program CLI11::CLI11 fmt::fmt)
install(TARGETS tidal-model RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
