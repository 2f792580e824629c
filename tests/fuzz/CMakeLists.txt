# libFuzzer targets for the parsers: volume files, MCAP logs (readers, check and recover),
# .msg files, the spirometry service's TOML, what tidal-igtlink reads from its clients. libFuzzer comes with Clang only, so they are
# built when the project is configured with it; tests/fuzz/run.sh builds and runs them all
# (.ci/run does, 30 s each):
#   bash tests/fuzz/run.sh build-fuzz 300        # or one by hand:
#   build-fuzz/bin/mcap_reader_fuzz -max_total_time=300 NEW_CORPUS tests/fuzz/corpus/mcap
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
  target_include_directories(mcap_reader_fuzz PRIVATE ${log_root} ${base_root})
  target_compile_options(mcap_reader_fuzz PRIVATE ${fuzz_flags})
  target_link_options(mcap_reader_fuzz PRIVATE ${fuzz_flags})
  target_link_libraries(mcap_reader_fuzz PRIVATE PkgConfig::ZSTD PkgConfig::LZ4 PkgConfig::ISAL ZLIB::ZLIB)

  add_executable(mcap_recover_fuzz mcap_recover_fuzz.cpp ${log}/records.cpp ${log}/compression.cpp
                                   ${log}/file.cpp ${log}/stream.cpp ${log}/writer.cpp
                                   ${log}/check.cpp ${log}/recover.cpp)
  tidal_include_root_of(msg msg_root)
  target_include_directories(mcap_recover_fuzz PRIVATE ${log_root} ${msg_root} ${base_root})
  target_compile_definitions(mcap_recover_fuzz PRIVATE TIDAL_VERSION="${PROJECT_VERSION}")
  target_compile_options(mcap_recover_fuzz PRIVATE ${fuzz_flags})
  target_link_options(mcap_recover_fuzz PRIVATE ${fuzz_flags})
  target_link_libraries(mcap_recover_fuzz PRIVATE PkgConfig::ZSTD PkgConfig::LZ4 PkgConfig::ISAL ZLIB::ZLIB)

  set(msggen ${PROJECT_SOURCE_DIR}/tools/msggen)
  add_executable(msg_parser_fuzz msg_parser_fuzz.cpp ${msggen}/parse.cpp ${msggen}/emit.cpp)
  target_include_directories(msg_parser_fuzz PRIVATE ${msggen} ${msg_root})
  target_compile_options(msg_parser_fuzz PRIVATE ${fuzz_flags})
  target_link_options(msg_parser_fuzz PRIVATE ${fuzz_flags})
  target_link_libraries(msg_parser_fuzz PRIVATE fmt::fmt)

  # The configuration code is compiled in (with the HID and camera settings checks it calls);
  # the rest of the service's library (the backends it names) is linked.
  set(spirometry ${PROJECT_SOURCE_DIR}/services/spirometry)
  add_executable(spirometry_config_fuzz spirometry_config_fuzz.cpp ${spirometry}/config.cpp
                                        ${spirometry}/devices/hid.cpp ${spirometry}/devices/v4l2.cpp
                                        ${PROJECT_SOURCE_DIR}/libs/config/toml_section.cpp)
  tidal_include_root_of(services/spirometry spirometry_root)
  tidal_include_root_of(config config_root)
  target_include_directories(spirometry_config_fuzz PRIVATE ${spirometry_root} ${config_root})
  target_compile_options(spirometry_config_fuzz PRIVATE ${fuzz_flags})
  target_link_options(spirometry_config_fuzz PRIVATE ${fuzz_flags})
  target_link_libraries(spirometry_config_fuzz PRIVATE tidal_spirometry_service)

  # What a client sends tidal-igtlink (TIDAL_IGTL): the incoming stream, cut by headers.
  if(TIDAL_HAVE_IGTL)
    set(igtlink ${PROJECT_SOURCE_DIR}/services/igtlink)
    add_executable(igtlink_incoming_fuzz igtlink_incoming_fuzz.cpp ${igtlink}/client.cpp)
    tidal_include_root_of(services/igtlink igtlink_root)
    target_include_directories(igtlink_incoming_fuzz PRIVATE ${igtlink_root})
    target_compile_options(igtlink_incoming_fuzz PRIVATE ${fuzz_flags})
    target_link_options(igtlink_incoming_fuzz PRIVATE ${fuzz_flags})
    target_link_libraries(igtlink_incoming_fuzz PRIVATE TidalOpenIGTLink fmt::fmt)
  endif()
endif()
