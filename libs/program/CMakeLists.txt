# What every Tidal executable shares: flags that refuse nonsense, output that survives its reader.
add_library(tidal_program STATIC output.cpp)
target_include_directories(tidal_program PUBLIC ${PROJECT_SOURCE_DIR}/libs)
target_link_libraries(tidal_program PUBLIC tidal_bus CLI11::CLI11 fmt::fmt)
