# The message generator: a parser and emitter library (unit-tested directly) and the
# tidal-msggen executable that the build runs on messages/*.msg.
add_library(tidal_msggen_core STATIC parse.cpp emit.cpp)
# It reads msg/descriptor.hpp, whose library it builds the messages of: that one root only.
tidal_include_root_of(msg msg_root)
target_include_directories(tidal_msggen_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${msg_root})
target_link_libraries(tidal_msggen_core PUBLIC fmt::fmt)

add_executable(tidal-msggen main.cpp)
target_link_libraries(tidal-msggen PRIVATE tidal_msggen_core CLI11::CLI11)

# tidal_add_messages(<target> PACKAGE <pkg> NAMESPACE <ns> INCLUDE_PREFIX <prefix>
#                    OUTPUT_ROOT <dir> MSG_FILES <file.msg>...)
# Generates <dir>/<prefix>/{<name>.hpp, all.hpp, descriptors.cpp}, compiles descriptors.cpp
# into <target> and puts <dir> on its public include path. Re-runs when a .msg file or the
# generator changes; headers whose text did not change keep their time stamps.
function(tidal_add_messages target)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "PACKAGE;NAMESPACE;INCLUDE_PREFIX;OUTPUT_ROOT"
                        "MSG_FILES")
  set(out_dir ${arg_OUTPUT_ROOT}/${arg_INCLUDE_PREFIX})
  set(outputs ${out_dir}/all.hpp ${out_dir}/descriptors.cpp)
  foreach(msg_file IN LISTS arg_MSG_FILES)
    get_filename_component(name ${msg_file} NAME_WE)
    # The generator's file-name rule (rosidl's), so the build knows every header up front.
    string(REGEX REPLACE "(.)([A-Z][a-z]+)" "\\1_\\2" snake "${name}")
    string(REGEX REPLACE "([a-z0-9])([A-Z])" "\\1_\\2" snake "${snake}")
    string(TOLOWER "${snake}" snake)
    list(APPEND outputs ${out_dir}/${snake}.hpp)
  endforeach()
  set(stamp ${out_dir}/generated.stamp)
  add_custom_command(
    OUTPUT ${stamp}
    BYPRODUCTS ${outputs}
    COMMAND tidal-msggen --out ${out_dir} --package ${arg_PACKAGE} --namespace ${arg_NAMESPACE}
            --include-prefix ${arg_INCLUDE_PREFIX} --stamp ${stamp} ${arg_MSG_FILES}
    DEPENDS tidal-msggen ${arg_MSG_FILES}
    COMMENT "Generating ${arg_PACKAGE} message types"
    VERBATIM)
  target_sources(${target} PRIVATE ${stamp} ${out_dir}/descriptors.cpp)
  target_include_directories(${target} PUBLIC ${arg_OUTPUT_ROOT})
endfunction()

# The executable fails the build on a bad definition and says where, gcc style.
add_test(NAME msggen.reports_errors_gcc_style
         COMMAND ${CMAKE_COMMAND} -DGENERATOR=$<TARGET_FILE:tidal-msggen>
                 -DOUT=${CMAKE_CURRENT_BINARY_DIR}/testdata_out
                 -DINPUTS=${CMAKE_CURRENT_SOURCE_DIR}/testdata/Broken.msg
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/testdata/expect_errors.cmake)
set_tests_properties(msggen.reports_errors_gcc_style PROPERTIES LABELS unit)
