# Build helpers: include roots that enforce the layering, and the optional parts.

# tidal_include_root(<target> <prefix>)
# Gives <target> an include root of its own in the build tree, holding one entry: <prefix>
# ("bus", "services/spirometry"), a link to the folder of the CMakeLists.txt that calls it.
# Whoever links <target> may `#include "<prefix>/…"`; no folder of the source tree that holds
# other parts is on any include path, so a library that includes a service header, or a tool
# that includes a service's internals, does not compile (ARCHITECTURE §3).
function(tidal_include_root target prefix)
  string(REPLACE "/" "_" name "${prefix}")
  set(root ${CMAKE_BINARY_DIR}/include/${name})
  get_filename_component(parent ${root}/${prefix} DIRECTORY)
  file(MAKE_DIRECTORY ${parent})
  file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR} ${root}/${prefix} SYMBOLIC)
  get_target_property(type ${target} TYPE)
  if(type STREQUAL "INTERFACE_LIBRARY")
    target_include_directories(${target} INTERFACE ${root})
  else()
    target_include_directories(${target} PUBLIC ${root})
  endif()
endfunction()

# The include root of <prefix> (made by tidal_include_root), for a target that needs another
# part's headers before that part's target exists (the message generator needs msg/).
function(tidal_include_root_of prefix out)
  string(REPLACE "/" "_" name "${prefix}")
  set(${out} ${CMAKE_BINARY_DIR}/include/${name} PARENT_SCOPE)
endfunction()

# Fails the configuration when any target puts a folder that holds several parts on an include
# path (the source root, libs/, services/, tools/): that would undo the include roots above.
function(tidal_check_layering)
  set(forbidden ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/libs ${PROJECT_SOURCE_DIR}/services
                ${PROJECT_SOURCE_DIR}/tools)
  set(folders ${PROJECT_SOURCE_DIR})
  while(folders)
    list(POP_FRONT folders folder)
    get_property(subfolders DIRECTORY ${folder} PROPERTY SUBDIRECTORIES)
    list(APPEND folders ${subfolders})
    get_property(targets DIRECTORY ${folder} PROPERTY BUILDSYSTEM_TARGETS)
    foreach(target IN LISTS targets)
      get_target_property(type ${target} TYPE)
      set(properties INTERFACE_INCLUDE_DIRECTORIES)
      if(NOT type STREQUAL "INTERFACE_LIBRARY")
        list(APPEND properties INCLUDE_DIRECTORIES)
      endif()
      foreach(property IN LISTS properties)
        get_target_property(dirs ${target} ${property})
        foreach(dir IN LISTS dirs)
          get_filename_component(dir "${dir}" ABSOLUTE)
          if(dir IN_LIST forbidden)
            message(FATAL_ERROR "${target}: ${property} holds ${dir}, which exposes every part "
                    "below it: give the target an include root of its own (tidal_include_root)")
          endif()
        endforeach()
      endforeach()
    endforeach()
  endwhile()
endfunction()

# tidal_part(<NAME> <doc>)
# Declares the cache option TIDAL_<NAME>: AUTO (the default: built when its dependencies are
# found), ON (the configuration fails when they are missing) or OFF (left out, nothing looked
# for). Sets TIDAL_LOOK_<NAME> in the caller: whether to look for the dependencies; after
# looking, tidal_part_found() decides.
macro(tidal_part name doc)
  set(TIDAL_${name} AUTO CACHE STRING "${doc}: AUTO (if found), ON (required) or OFF")
  set_property(CACHE TIDAL_${name} PROPERTY STRINGS AUTO ON OFF)
  string(TOUPPER "${TIDAL_${name}}" _tidal_value)
  if(NOT _tidal_value MATCHES "^(AUTO|ON|OFF)$")
    message(FATAL_ERROR "TIDAL_${name} is '${TIDAL_${name}}': give AUTO, ON or OFF")
  endif()
  if(_tidal_value STREQUAL "OFF")
    set(TIDAL_LOOK_${name} OFF)
  else()
    set(TIDAL_LOOK_${name} ON)
  endif()
endmacro()

# tidal_missing(<out> <variable> <package> ...): the Debian packages of those pairs whose
# variable is false (a find_* result), joined by spaces.
function(tidal_missing out)
  set(missing "")
  while(ARGN)
    list(POP_FRONT ARGN variable package)
    if(NOT ${variable})
      list(APPEND missing ${package})
    endif()
  endwhile()
  list(JOIN missing " " missing)
  set(${out} "${missing}" PARENT_SCOPE)
endfunction()

# tidal_part_found(<NAME> "<missing packages>")
# After looking: sets TIDAL_HAVE_<NAME> in the caller (built when nothing is missing, unless
# OFF) and says in one line whether the part is built; ON with something missing is an error.
macro(tidal_part_found name missing)
  string(TOUPPER "${TIDAL_${name}}" _tidal_value)
  if(_tidal_value STREQUAL "OFF")
    set(TIDAL_HAVE_${name} OFF)
    message(STATUS "TIDAL_${name}=OFF: not built")
  elseif("${missing}" STREQUAL "")
    set(TIDAL_HAVE_${name} ON)
    message(STATUS "TIDAL_${name}=${_tidal_value}: built")
  elseif(_tidal_value STREQUAL "ON")
    message(FATAL_ERROR "TIDAL_${name}=ON, but its libraries are missing: apt install "
                        "${missing} (or configure with -DTIDAL_${name}=AUTO or OFF)")
  else()
    set(TIDAL_HAVE_${name} OFF)
    message(STATUS "TIDAL_${name}=AUTO: not built, missing ${missing}")
  endif()
endmacro()

# tidal_pkg_part(<NAME> <pkg-config module> <Debian package> <doc>)
# A part that is one pkg-config library: declared, looked for, decided; its library is the
# imported target PkgConfig::<NAME>.
macro(tidal_pkg_part name module package doc)
  tidal_part(${name} "${doc}")
  set(_tidal_missing "")
  if(TIDAL_LOOK_${name})
    pkg_check_modules(${name} QUIET IMPORTED_TARGET GLOBAL ${module})
    if(NOT ${name}_FOUND)
      set(_tidal_missing ${package})
    endif()
  endif()
  tidal_part_found(${name} "${_tidal_missing}")
endmacro()

# tidal_part_definitions(<target> <NAME>...): TIDAL_HAVE_<NAME>=1 or 0 for the target's sources.
function(tidal_part_definitions target)
  foreach(name IN LISTS ARGN)
    if(TIDAL_HAVE_${name})
      target_compile_definitions(${target} PRIVATE TIDAL_HAVE_${name}=1)
    else()
      target_compile_definitions(${target} PRIVATE TIDAL_HAVE_${name}=0)
    endif()
  endforeach()
endfunction()
