# MCAP logs, written and read from the specification: records, chunk compression (zstd and
# LZ4 frames from Debian), checked file I/O, the writer, the streamed and the indexed reader,
# checking a log against its indexes and summary, and recovering a damaged one.
add_library(tidal_log STATIC records.cpp compression.cpp file.cpp writer.cpp stream.cpp reader.cpp
                             check.cpp recover.cpp)
tidal_include_root(tidal_log log)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET GLOBAL libzstd)  # the unit tests too
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET GLOBAL liblz4)
find_package(ZLIB REQUIRED)  # crc32: CRC-32 as MCAP computes it
target_link_libraries(tidal_log PUBLIC tidal_base tidal_msg PRIVATE PkgConfig::ZSTD PkgConfig::LZ4 ZLIB::ZLIB)
target_compile_definitions(tidal_log PRIVATE TIDAL_VERSION="${PROJECT_VERSION}")  # Header.library
