# Runs `registration_bench --quick --json --tools TOOLS` and checks its rows: every stdout line
# is one JSON object with the documented keys, every number finite (pleura_mean_mm may be null),
# each tool once at 32³, and the peers there when the configuration found them (TIDAL_PEERS).
# It asserts nothing on accuracy or timings.
#   cmake -DBENCH=<registration_bench> -DTOOLS=tidal,elastix,plastimatch
#         -DEXPECT_ELASTIX=ON|OFF -DEXPECT_PLASTIMATCH=ON|OFF -P check_rows.cmake
cmake_minimum_required(VERSION 3.25)
execute_process(COMMAND ${BENCH} --quick --json --tools ${TOOLS}
                OUTPUT_VARIABLE out ERROR_VARIABLE err RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "registration_bench --quick --json exited with ${rc}:\n${err}")
endif()

set(tools tidal-diffusive tidal-sliding)
if(EXPECT_ELASTIX)
  list(APPEND tools elastix)
endif()
if(EXPECT_PLASTIMATCH)
  list(APPEND tools plastimatch)
endif()
set(numbers seconds mean_mm p95_mm min_jacobian lungs_mean_mm lungs_p95_mm liver_mean_mm
            liver_p95_mm body_mean_mm folded_voxels motion_mm ssd_before ssd_after)

string(REPLACE "\n" ";" lines "${out}")
set(seen "")
foreach(line IN LISTS lines)
  if(line STREQUAL "")
    continue()
  endif()
  string(JSON kind ERROR_VARIABLE bad TYPE "${line}")
  if(bad OR NOT kind STREQUAL "OBJECT")
    message(FATAL_ERROR "not a JSON object: ${line}")
  endif()
  string(JSON tool GET "${line}" tool)
  string(JSON grid GET "${line}" grid)
  foreach(key IN LISTS numbers)
    string(JSON type ERROR_VARIABLE missing TYPE "${line}" ${key})
    # fmt prints a non-finite double as inf or nan, which is no JSON number.
    if(missing OR NOT type STREQUAL "NUMBER")
      message(FATAL_ERROR "${key} is missing or not a finite number: ${line}")
    endif()
  endforeach()
  # Null where the band along the pleura holds no voxel (grids coarser than 10 mm, as --quick's).
  string(JSON type ERROR_VARIABLE missing TYPE "${line}" pleura_mean_mm)
  if(missing OR NOT (type STREQUAL "NUMBER" OR type STREQUAL "NULL"))
    message(FATAL_ERROR "pleura_mean_mm is missing or not a number or null: ${line}")
  endif()
  if(NOT tool IN_LIST tools OR NOT grid EQUAL 32)
    message(FATAL_ERROR "unexpected row: ${line}")
  endif()
  if(tool IN_LIST seen)
    message(FATAL_ERROR "row twice: ${tool}")
  endif()
  list(APPEND seen "${tool}")
endforeach()

foreach(tool IN LISTS tools)
  if(NOT tool IN_LIST seen)
    message(FATAL_ERROR "missing row ${tool}; stderr:\n${err}")
  endif()
endforeach()
list(LENGTH seen count)
message(STATUS "registration_bench: ${count} rows, all present and well formed")
