# The project's base, below every other library: the clocks, the error type.
add_library(tidal_base INTERFACE)
tidal_include_root(tidal_base base)
