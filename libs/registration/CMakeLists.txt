# Dense variational registration: distance terms, their forces, regularisers, the pyramid.
add_library(tidal_registration STATIC
  regularizers.cpp
  registration.cpp
)
target_link_libraries(tidal_registration PUBLIC tidal_motion tidal_volume Threads::Threads fmt::fmt)
