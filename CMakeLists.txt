cmake_minimum_required(VERSION 3.25)
project(tidal VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TIDAL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(TIDAL_BENCH "Build the benchmarks in bench/" ON)

# Every executable, tools and services alike, lands in build/bin.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

add_compile_options(-Wall -Wextra -Werror)
if(TIDAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Threads REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(GTest REQUIRED)

enable_testing()

add_subdirectory(tools/msggen)   # the message generator, run at build time
add_subdirectory(libs/msg)       # generated message types, CDR and JSON
add_subdirectory(libs/bus)       # shared-memory topics
add_subdirectory(libs/volume)    # grids, fields, sampling, volume files
add_subdirectory(libs/motion)    # field algebra, regression model, phantom
add_subdirectory(libs/registration)  # variational registration
add_subdirectory(libs/log)       # MCAP logs: writer and reader
add_subdirectory(libs/program)   # what every executable shares: checked flags, output
add_subdirectory(tools/tidal)    # the `tidal` command
add_subdirectory(services/model) # tidal-model: surrogate samples to motion fields
add_subdirectory(services/spirometry) # tidal-spirometry: breathing devices to surrogate samples
add_subdirectory(tools/device_emulator) # tidal-device-emulator: a Modbus breathing device
add_subdirectory(tests)
if(TIDAL_BENCH)
  add_subdirectory(bench)
endif()
