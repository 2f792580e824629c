# What every Tidal executable shares: flags that refuse nonsense, output that survives its reader.
add_library(tidal_program STATIC output.cpp)
tidal_include_root(tidal_program program)
target_link_libraries(tidal_program PUBLIC tidal_bus CLI11::CLI11 fmt::fmt)
