# What a HID report holds: numbers at byte offsets (their types, byte order, the names a
# configuration file gives them). tidal-spirometry's and tidal-haptics' hid backends share it.
add_library(tidal_hid STATIC report_values.cpp)
tidal_include_root(tidal_hid hid)
target_link_libraries(tidal_hid PUBLIC tidal_base)
if(TIDAL_HAVE_HID)  # the devices themselves, through hidapi
  target_sources(tidal_hid PRIVATE hidapi_device.cpp)
  target_link_libraries(tidal_hid PRIVATE PkgConfig::HID)
endif()
