# Runs tidal-msggen on a broken .msg file: it must fail, write nothing, and name every
# error as file:line: error: ...
execute_process(COMMAND ${GENERATOR} --out ${OUT} ${INPUTS}
                RESULT_VARIABLE result ERROR_VARIABLE errors)
if(result EQUAL 0)
  message(FATAL_ERROR "tidal-msggen accepted ${INPUTS}")
endif()
foreach(expected
    "Broken.msg:3: error: field `name`: messages live in shared memory, so strings need a bound"
    "Broken.msg:4: error: unbounded array `samples` must be the last field"
    "Broken.msg:5: error: 300 is out of range for uint8"
    "3 errors in the message definitions")
  string(FIND "${errors}" "${expected}" position)
  if(position EQUAL -1)
    message(FATAL_ERROR "expected \"${expected}\" in:\n${errors}")
  endif()
endforeach()
if(EXISTS ${OUT}/all.hpp)
  message(FATAL_ERROR "tidal-msggen wrote ${OUT}/all.hpp despite errors")
endif()
