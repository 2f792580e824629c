# Grids, fields, sampling and volume file formats.
add_library(tidal_volume STATIC
  geometry.cpp
  picture.cpp
  picture_text.cpp
  io.cpp
  nifti.cpp
  metaimage.cpp
  dicom.cpp
  patient.cpp
  atomic_file.cpp
  reading.cpp
)
target_include_directories(tidal_volume PUBLIC ${PROJECT_SOURCE_DIR}/libs)
find_package(PNG REQUIRED)
# Text on pictures: fontconfig finds the font, FreeType draws it.
find_package(Freetype REQUIRED)
find_package(Fontconfig REQUIRED)
find_package(ZLIB REQUIRED)
find_package(GDCM REQUIRED)
# Debian's NIFTIConfig.cmake names files that the package does not ship: find the library.
find_path(NIFTI_INCLUDE_DIR nifti2_io.h PATH_SUFFIXES nifti REQUIRED)
find_library(NIFTI2_LIBRARY nifti2 REQUIRED)
find_library(ZNZ_LIBRARY znz REQUIRED)
# OpenVDB ships its find module, not a config; it needs Imath linked explicitly (PLATFORM.md).
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_library(IMATH_LIBRARY Imath-3_1 REQUIRED)
# OpenVDB logs through log4cplus; patient.cpp sends that log to stderr.
find_library(LOG4CPLUS_LIBRARY log4cplus REQUIRED)
target_include_directories(tidal_volume PRIVATE ${NIFTI_INCLUDE_DIR})
target_link_libraries(tidal_volume
  PUBLIC fmt::fmt
  PRIVATE PNG::PNG ZLIB::ZLIB gdcmMSFF ${NIFTI2_LIBRARY} ${ZNZ_LIBRARY} OpenVDB::openvdb
          ${IMATH_LIBRARY} ${LOG4CPLUS_LIBRARY} Freetype::Freetype Fontconfig::Fontconfig)
