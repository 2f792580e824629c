# Preprocesses a file holding `#include "<HEADER>"` with the include path INCLUDES (separated by
# '|') and checks the outcome: PASS, it preprocesses; FAIL, it stops because HEADER is not found
# (any other failure fails the test too, so that a broken probe cannot pass for a refusal).
#   cmake -DCXX=c++ -DHEADER=a/b.hpp -DEXPECT=PASS|FAIL -DOUT=probe.cpp -DINCLUDES="x|y"
#         -P check_include.cmake
cmake_minimum_required(VERSION 3.25)
file(WRITE ${OUT} "#include \"${HEADER}\"\n")
string(REPLACE "|" ";" dirs "${INCLUDES}")
set(flags -std=c++20 -E -o /dev/null)
foreach(dir IN LISTS dirs)
  list(APPEND flags -I${dir})
endforeach()
execute_process(COMMAND ${CXX} ${flags} ${OUT} RESULT_VARIABLE rc OUTPUT_VARIABLE out
                ERROR_VARIABLE err)
if(EXPECT STREQUAL "PASS")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "#include \"${HEADER}\" should compile here, but:\n${err}")
  endif()
elseif(rc EQUAL 0)
  message(FATAL_ERROR "#include \"${HEADER}\" compiles with ${INCLUDES}: the layering leaks")
elseif(NOT err MATCHES "${HEADER}: No such file or directory")
  message(FATAL_ERROR "#include \"${HEADER}\" failed for another reason than a missing header:\n"
                      "${err}")
endif()
