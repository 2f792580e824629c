# Recording bus topics into MCAP logs and playing them back (`tidal record`, `tidal play`):
# the bus on one side, libs/log on the other; XXH3 (Debian's libxxhash) hashes motion fields.
add_library(tidal_recording STATIC recorder.cpp player.cpp)
tidal_include_root(tidal_recording recording)
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
target_link_libraries(tidal_recording PUBLIC tidal_bus tidal_log tidal_msg PRIVATE PkgConfig::XXHASH fmt::fmt Threads::Threads)
