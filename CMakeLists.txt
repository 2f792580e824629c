cmake_minimum_required(VERSION 3.25)
project(tidal VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "VR needle-puncture training on a breathing virtual patient")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
include(GNUInstallDirs)
include(cmake/tidal.cmake)

option(TIDAL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(TIDAL_BENCH "Build the benchmarks in bench/" ON)
option(TIDAL_WERROR "Treat compiler warnings as errors (CI and scripts/ turn it on)" OFF)

# Every executable, tools and services alike, lands in build/bin.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

add_compile_options(-Wall -Wextra)
if(TIDAL_WERROR)
  add_compile_options(-Werror)
endif()
if(TIDAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Threads REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(GTest REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(TOMLPLUSPLUS REQUIRED IMPORTED_TARGET GLOBAL tomlplusplus)

# The optional parts (docs/getting-started.md "Build options"): each TIDAL_<PART> is AUTO (built
# when its libraries are found), ON (required) or OFF. The bus, the volumes and the patient
# package (OpenVDB), the model and its service, and tidal-spirometry's sim and file backends are
# always built.
tidal_part(GL "tidal-render and its tests: GLFW, epoxy, EGL")
if(TIDAL_LOOK_GL)
  find_package(glfw3 3.3 CONFIG QUIET)
  pkg_check_modules(EPOXY QUIET IMPORTED_TARGET GLOBAL epoxy)
  pkg_check_modules(EGL QUIET IMPORTED_TARGET GLOBAL egl)
  tidal_missing(gl_missing glfw3_FOUND libglfw3-dev EPOXY_FOUND libepoxy-dev EGL_FOUND libegl-dev)
endif()
tidal_part_found(GL "${gl_missing}")

tidal_pkg_part(HID hidapi-hidraw libhidapi-dev
               "tidal-spirometry's and tidal-haptics' hid backends on a real device (hidapi)")
# libspnav has no pkg-config file in Debian; its static library calls Xlib (SPNAV_USE_X11).
tidal_part(SPACENAV "tidal-haptics' spacenav backend for a SpaceMouse (libspnav, spacenavd)")
if(TIDAL_LOOK_SPACENAV)
  find_path(TIDAL_SPNAV_INCLUDE spnav.h)
  find_library(TIDAL_SPNAV_LIBRARY spnav)
  find_package(X11 QUIET)
  tidal_missing(spacenav_missing TIDAL_SPNAV_INCLUDE libspnav-dev TIDAL_SPNAV_LIBRARY libspnav-dev
                X11_FOUND libx11-dev)
endif()
tidal_part_found(SPACENAV "${spacenav_missing}")
tidal_pkg_part(V4L2 libv4l2 libv4l-dev "tidal-spirometry's v4l2 backend on a real camera (libv4l2)")
tidal_pkg_part(MODBUS libmodbus libmodbus-dev
               "tidal-spirometry's modbus backends and tidal-device-emulator (libmodbus)")

# libopenigtlink's CMake file names its library and headers but makes no target: one is made here.
tidal_part(IGTL "tidal-igtlink, the OpenIGTLink server for 3D Slicer (libopenigtlink)")
if(TIDAL_LOOK_IGTL)
  find_package(OpenIGTLink CONFIG QUIET)
  if(OpenIGTLink_FOUND)
    find_library(TIDAL_IGTL_LIBRARY OpenIGTLink HINTS ${OpenIGTLink_LIBRARY_DIRS})
  endif()
  tidal_missing(igtl_missing TIDAL_IGTL_LIBRARY libopenigtlink-dev)
endif()
tidal_part_found(IGTL "${igtl_missing}")
if(TIDAL_HAVE_IGTL)
  add_library(TidalOpenIGTLink INTERFACE IMPORTED)
  target_include_directories(TidalOpenIGTLink SYSTEM INTERFACE ${OpenIGTLink_INCLUDE_DIRS})
  target_link_libraries(TidalOpenIGTLink INTERFACE ${TIDAL_IGTL_LIBRARY})
endif()

# Cyclone DDS's CMake package (cyclonedds-dev) and its idlc (cyclonedds-tools, for the tests'
# plain DDS reader); SHA-256 for ROS 2 type hashes from OpenSSL (libssl-dev).
tidal_part(DDS "tidal-bridge: topics to and from other hosts and ROS 2 over DDS (Cyclone DDS)")
if(TIDAL_LOOK_DDS)
  find_package(CycloneDDS CONFIG QUIET)
  find_package(OpenSSL QUIET)
  find_program(TIDAL_IDLC idlc)
  tidal_missing(dds_missing CycloneDDS_FOUND cyclonedds-dev OPENSSL_FOUND libssl-dev
                TIDAL_IDLC cyclonedds-tools)
endif()
tidal_part_found(DDS "${dds_missing}")

tidal_part(DICOM "DICOM series import, `tidal import dicom` (GDCM)")
if(TIDAL_LOOK_DICOM)
  find_package(GDCM QUIET)
endif()
tidal_missing(dicom_missing GDCM_FOUND libgdcm-dev)
tidal_part_found(DICOM "${dicom_missing}")

# The peers Tidal is compared with or checked against: iceoryx (bench/bus_latency), elastix and
# plastimatch (bench/registration, tests), DCMTK (DICOM tests). AUTO uses each one it finds.
tidal_part(PEERS "Peers in benchmarks and tests: iceoryx, elastix, plastimatch, DCMTK")
foreach(peer ICEORYX ELASTIX PLASTIMATCH DCMTK)
  set(TIDAL_HAVE_${peer} OFF)
endforeach()
if(TIDAL_LOOK_PEERS)
  find_package(iceoryx_posh CONFIG QUIET)
  find_program(TIDAL_ELASTIX elastix)
  find_program(TIDAL_TRANSFORMIX transformix)
  find_program(TIDAL_PLASTIMATCH plastimatch)
  find_program(TIDAL_DCMODIFY dcmodify)
  tidal_missing(peers_missing iceoryx_posh_FOUND libiceoryx-posh-dev TIDAL_ELASTIX elastix
                TIDAL_PLASTIMATCH plastimatch TIDAL_DCMODIFY dcmtk)
  if(iceoryx_posh_FOUND)
    set(TIDAL_HAVE_ICEORYX ON)
  endif()
  if(TIDAL_ELASTIX AND TIDAL_TRANSFORMIX)
    set(TIDAL_HAVE_ELASTIX ON)
  endif()
  if(TIDAL_PLASTIMATCH)
    set(TIDAL_HAVE_PLASTIMATCH ON)
  endif()
  if(TIDAL_DCMODIFY)
    set(TIDAL_HAVE_DCMTK ON)
  endif()
endif()
tidal_part_found(PEERS "${peers_missing}")

enable_testing()

add_subdirectory(tools/msggen)   # the message generator, run at build time
add_subdirectory(libs/base)      # clocks, the error type, Result, threads
add_subdirectory(libs/msg)       # generated message types, CDR and JSON
add_subdirectory(libs/bus)       # shared-memory topics
add_subdirectory(libs/volume)    # grids, fields, sampling, volume files
add_subdirectory(libs/motion)    # field algebra, regression model, phantom
add_subdirectory(libs/registration)  # variational registration
add_subdirectory(libs/log)       # MCAP logs: writer and reader
add_subdirectory(libs/recording) # recording topics into logs, playing logs back
add_subdirectory(libs/program)   # what every executable shares: checked flags, output
add_subdirectory(libs/config)    # TOML files with located errors
add_subdirectory(libs/spirometer)  # breathing devices' register maps, calibration, traces
add_subdirectory(libs/haptic)    # the needle force model, the serial haptic protocol
add_subdirectory(launch)         # the launcher's library: launch files, supervision
add_subdirectory(libs/hid)       # numbers in HID reports (the hid backends)
add_subdirectory(tools/tidal)    # the `tidal` command
add_subdirectory(services/model) # tidal-model: surrogate samples to motion fields
add_subdirectory(services/spirometry) # tidal-spirometry: breathing devices to surrogate samples
add_subdirectory(services/haptics)   # tidal-haptics: the needle at 1 kHz
if(TIDAL_HAVE_GL)
  add_subdirectory(services/render)  # tidal-render: the breathing patient in stereo
endif()
if(TIDAL_HAVE_IGTL)
  add_subdirectory(services/igtlink)  # tidal-igtlink: the needle to 3D Slicer (OpenIGTLink)
endif()
if(TIDAL_HAVE_DDS)
  add_subdirectory(services/bridge)  # tidal-bridge: topics to other hosts and ROS 2 (DDS)
endif()
if(TIDAL_HAVE_MODBUS)
  add_subdirectory(tools/device_emulator) # tidal-device-emulator: a Modbus breathing device
endif()
add_subdirectory(tests)
if(TIDAL_BENCH)
  add_subdirectory(bench)
endif()
tidal_check_layering()

# Installed: the executables (install(TARGETS) beside each), the documentation, the message
# definitions, and the station launch files once launch/ exists.
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY messages/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tidal/messages)
if(EXISTS ${PROJECT_SOURCE_DIR}/launch)
  install(DIRECTORY launch/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tidal/launch USE_SOURCE_PERMISSIONS
          FILES_MATCHING PATTERN "*.toml" PATTERN "*.sh")
endif()

# `cpack -G DEB` in the build folder: tidal_<version>_<arch>.deb, its dependencies found by
# dpkg-shlibdeps from what the executables link.
set(CPACK_PACKAGE_NAME tidal)
set(CPACK_PACKAGE_VENDOR "Tidal")
set(CPACK_PACKAGE_CONTACT "Tidal maintainers <tidal@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_PACKAGE_INSTALL_DIRECTORY /usr)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# Not linked, so dpkg-shlibdeps cannot see them: the font fontconfig finds for text on pictures,
# and the Mesa drivers EGL loads for tidal-render (llvmpipe where there is no GPU).
set(CPACK_DEBIAN_PACKAGE_DEPENDS "fonts-dejavu-core")
if(TIDAL_HAVE_GL)
  string(APPEND CPACK_DEBIAN_PACKAGE_DEPENDS ", libgl1-mesa-dri")
endif()
set(CPACK_STRIP_FILES ON)
include(CPack)
