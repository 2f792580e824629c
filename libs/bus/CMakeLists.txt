add_library(tidal_bus STATIC
  names.cpp
  process.cpp
  futex.cpp
  segment.cpp
  publisher.cpp
  subscriber.cpp
  discovery.cpp
)
tidal_include_root(tidal_bus bus)
target_link_libraries(tidal_bus PUBLIC tidal_base tidal_msg fmt::fmt Threads::Threads)
