# The layering the build enforces (ARCHITECTURE §3): each target sees only the include roots of
# what it links, so a library that includes a service, or a tool a service's internals, does
# not compile. Each test preprocesses one #include with a real target's include path.
#
# tidal_layering_test(<name> <target> <header> PASS|FAIL)
function(tidal_layering_test name target header expect)
  add_test(NAME layering.${name}
           COMMAND ${CMAKE_COMMAND} -DCXX=${CMAKE_CXX_COMPILER} -DHEADER=${header}
                   -DEXPECT=${expect} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/${name}.cpp
                   "-DINCLUDES=$<JOIN:$<TARGET_PROPERTY:${target},INCLUDE_DIRECTORIES>,|>"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/check_include.cmake)
  set_tests_properties(layering.${name} PROPERTIES LABELS unit)
endfunction()

tidal_layering_test(library_sees_its_own_headers tidal_motion motion/phantom.hpp PASS)
tidal_layering_test(library_sees_what_it_links tidal_motion volume/volume.hpp PASS)
tidal_layering_test(library_cannot_include_a_service tidal_motion
                    services/model/model_service.hpp FAIL)
tidal_layering_test(library_cannot_include_what_it_does_not_link tidal_bus volume/volume.hpp FAIL)
tidal_layering_test(tool_cannot_include_a_service tidal services/spirometry/config.hpp FAIL)
tidal_layering_test(service_cannot_include_another_service tidal_model_service
                    services/spirometry/device.hpp FAIL)
if(TIDAL_HAVE_MODBUS)
  tidal_layering_test(emulator_sees_the_spirometer_library tidal-device-emulator
                      spirometer/modbus_map.hpp PASS)
  tidal_layering_test(emulator_cannot_include_the_spirometry_service tidal-device-emulator
                      services/spirometry/devices/modbus.hpp FAIL)
endif()
