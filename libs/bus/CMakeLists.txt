add_library(tidal_bus STATIC
  names.cpp
  process.cpp
  futex.cpp
  segment.cpp
  publisher.cpp
  subscriber.cpp
  discovery.cpp
)
target_include_directories(tidal_bus PUBLIC ${PROJECT_SOURCE_DIR}/libs)
target_link_libraries(tidal_bus PUBLIC tidal_msg fmt::fmt Threads::Threads)
