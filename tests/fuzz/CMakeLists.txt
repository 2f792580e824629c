# libFuzzer targets for the volume file parsers and the MCAP readers. libFuzzer comes with
# Clang only, so they are built when the project is configured with it:
#   cmake -S . -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DTIDAL_BENCH=OFF
#   ninja -C build-fuzz volume_files_fuzz mcap_reader_fuzz
#   build-fuzz/bin/volume_files_fuzz -max_total_time=300 CORPUS_DIR
#   build-fuzz/bin/mcap_reader_fuzz -max_total_time=300 CORPUS_DIR
# The parsers are compiled into the target itself, so that they carry the coverage flags.
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  find_package(ZLIB REQUIRED)
  set(volume ${PROJECT_SOURCE_DIR}/libs/volume)
  add_executable(volume_files_fuzz volume_files_fuzz.cpp ${volume}/nifti.cpp
                                   ${volume}/metaimage.cpp ${volume}/geometry.cpp
                                   ${volume}/reading.cpp ${volume}/atomic_file.cpp)
  tidal_include_root_of(volume volume_root)
  tidal_include_root_of(base base_root)
  target_include_directories(volume_files_fuzz PRIVATE ${volume_root} ${base_root}
                                                       ${NIFTI_INCLUDE_DIR})
  set(fuzz_flags -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  target_compile_options(volume_files_fuzz PRIVATE ${fuzz_flags})
  target_link_options(volume_files_fuzz PRIVATE ${fuzz_flags})
  target_link_libraries(volume_files_fuzz PRIVATE fmt::fmt ${NIFTI2_LIBRARY} ${ZNZ_LIBRARY}
                                                  ZLIB::ZLIB)

  set(log ${PROJECT_SOURCE_DIR}/libs/log)
  add_executable(mcap_reader_fuzz mcap_reader_fuzz.cpp ${log}/records.cpp ${log}/compression.cpp
                                  ${log}/file.cpp ${log}/stream.cpp ${log}/reader.cpp)
  tidal_include_root_of(log log_root)
  target_include_directories(mcap_reader_fuzz PRIVATE ${log_root})
  target_compile_options(mcap_reader_fuzz PRIVATE ${fuzz_flags})
  target_link_options(mcap_reader_fuzz PRIVATE ${fuzz_flags})
  target_link_libraries(mcap_reader_fuzz PRIVATE PkgConfig::ZSTD PkgConfig::LZ4 ZLIB::ZLIB)
endif()
