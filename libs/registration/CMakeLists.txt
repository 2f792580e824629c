# Dense variational registration: distance terms, their forces, regularisers, the pyramid.
add_library(tidal_registration STATIC
  regularizers.cpp
  registration.cpp
)
tidal_include_root(tidal_registration registration)
target_link_libraries(tidal_registration PUBLIC tidal_motion tidal_volume Threads::Threads fmt::fmt)
