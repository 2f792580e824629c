# Grids, fields, sampling and volume file formats.
add_library(tidal_volume STATIC
  geometry.cpp
  picture.cpp
)
target_include_directories(tidal_volume PUBLIC ${PROJECT_SOURCE_DIR}/libs)
find_package(PNG REQUIRED)
target_link_libraries(tidal_volume PUBLIC fmt::fmt PRIVATE PNG::PNG)
