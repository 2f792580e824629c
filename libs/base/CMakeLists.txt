# The project's base, below every other library: the clocks, the error type and Result, and the
# threads that split work (parallel_for, ThreadTeam).
add_library(tidal_base STATIC thread_team.cpp)
tidal_include_root(tidal_base base)
target_link_libraries(tidal_base PUBLIC Threads::Threads PRIVATE fmt::fmt)
