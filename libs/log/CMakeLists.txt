# MCAP logs, written and read from the specification: records, chunk compression (zstd and
# LZ4 frames from Debian), checked file I/O, the writer, the streamed and the indexed reader,
# checking a log against its indexes and summary, and recovering a damaged one.
add_library(tidal_log STATIC records.cpp compression.cpp file.cpp writer.cpp stream.cpp reader.cpp
                             check.cpp recover.cpp)
tidal_include_root(tidal_log log)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET GLOBAL libzstd)  # the unit tests too
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET GLOBAL liblz4)
# CRC-32 as MCAP computes it: ISA-L's crc32_gzip_refl (zlib's crc32 is 15x slower, the chunk
# CRC of a 25 MB field took 10 ms of the writer thread), zlib's crc32_combine.
pkg_check_modules(ISAL REQUIRED IMPORTED_TARGET GLOBAL libisal)
find_package(ZLIB REQUIRED)
target_link_libraries(tidal_log PUBLIC tidal_base tidal_msg
                      PRIVATE PkgConfig::ZSTD PkgConfig::LZ4 PkgConfig::ISAL ZLIB::ZLIB)
target_compile_definitions(tidal_log PRIVATE TIDAL_VERSION="${PROJECT_VERSION}")  # Header.library
