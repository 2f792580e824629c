# The launcher (`tidal launch`): launch files read into a station, and its supervision.
add_library(tidal_launch STATIC
  substitution.cpp
  station_file.cpp
  child.cpp
  supervisor.cpp
)
tidal_include_root(tidal_launch launch)
target_link_libraries(tidal_launch PUBLIC tidal_base tidal_config tidal_bus tidal_msg
                      PRIVATE fmt::fmt)
