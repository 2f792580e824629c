# Grids, fields, sampling and volume file formats.
add_library(tidal_volume STATIC
  geometry.cpp
  picture.cpp
  picture_text.cpp
  io.cpp
  nifti.cpp
  metaimage.cpp
  patient.cpp
  atomic_file.cpp
  reading.cpp
)
tidal_include_root(tidal_volume volume)
find_package(PNG REQUIRED)
# Text on pictures: fontconfig finds the font, FreeType draws it.
find_package(Freetype REQUIRED)
find_package(Fontconfig REQUIRED)
find_package(ZLIB REQUIRED)
# Debian's NIFTIConfig.cmake names files that the package does not ship: find the library.
find_path(NIFTI_INCLUDE_DIR nifti2_io.h PATH_SUFFIXES nifti REQUIRED)
find_library(NIFTI2_LIBRARY nifti2 REQUIRED)
find_library(ZNZ_LIBRARY znz REQUIRED)
# OpenVDB ships its find module, not a config, in <prefix>/lib/<multiarch>/cmake/OpenVDB on
# Debian; it needs Imath linked explicitly (PLATFORM.md).
find_path(OPENVDB_MODULE_DIR FindOpenVDB.cmake
          PATHS ${CMAKE_PREFIX_PATH} ${CMAKE_SYSTEM_PREFIX_PATH}
          PATH_SUFFIXES lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/OpenVDB lib/cmake/OpenVDB
                        lib64/cmake/OpenVDB
          NO_DEFAULT_PATH REQUIRED)
list(APPEND CMAKE_MODULE_PATH ${OPENVDB_MODULE_DIR})
find_package(OpenVDB REQUIRED)
find_library(IMATH_LIBRARY Imath-3_1 REQUIRED)
# OpenVDB logs through log4cplus; patient.cpp sends that log to stderr.
find_library(LOG4CPLUS_LIBRARY log4cplus REQUIRED)
target_include_directories(tidal_volume PRIVATE ${NIFTI_INCLUDE_DIR})
target_link_libraries(tidal_volume
  PUBLIC tidal_base fmt::fmt
  PRIVATE PNG::PNG ZLIB::ZLIB ${NIFTI2_LIBRARY} ${ZNZ_LIBRARY} OpenVDB::openvdb ${IMATH_LIBRARY}
          ${LOG4CPLUS_LIBRARY} Freetype::Freetype Fontconfig::Fontconfig)
# DICOM import through GDCM (TIDAL_DICOM); without it read_dicom_series says the build lacks it.
if(TIDAL_HAVE_DICOM)
  target_sources(tidal_volume PRIVATE dicom.cpp)
  target_link_libraries(tidal_volume PRIVATE gdcmMSFF)
else()
  target_sources(tidal_volume PRIVATE dicom_missing.cpp)
endif()
