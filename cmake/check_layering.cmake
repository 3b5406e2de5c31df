# The core library (include/hfvc/* and src/* outside sim/ and plant/) is the real-time chain a
# user links into their own loop: it must not include the simulation, the plant, or their
# dependencies (MuJoCo, yaml-cpp, nlohmann-json). Run at build time before the core compiles
# (CMakeLists.txt: target hfvc_layering), and by ctest on a planted violation
# (layering_check_catches_a_violation).
#   cmake -DROOT=<folder with include/ and src/> [-DSTAMP=<file to touch>] -P check_layering.cmake
if(NOT ROOT)
  message(FATAL_ERROR "check_layering: give -DROOT=<source folder>")
endif()
file(GLOB_RECURSE _files RELATIVE "${ROOT}" "${ROOT}/include/hfvc/*" "${ROOT}/src/*")
set(_bad "")
foreach(f IN LISTS _files)
  if(f MATCHES "^(include/hfvc|src)/(sim|plant)/")
    continue()
  endif()
  file(STRINGS "${ROOT}/${f}" _lines REGEX "^[ \t]*#[ \t]*include")
  foreach(l IN LISTS _lines)
    if(l MATCHES "[\"</](sim|plant)/|mujoco|yaml-cpp|nlohmann")
      string(STRIP "${l}" l)
      list(APPEND _bad "${f}: ${l}")
    endif()
  endforeach()
endforeach()
if(_bad)
  list(JOIN _bad "\n  " _text)
  message(FATAL_ERROR "check_layering: the core includes the simulation or its dependencies "
                      "(docs/conventions.md#layering):\n  ${_text}")
endif()
if(STAMP)
  file(TOUCH "${STAMP}")
endif()
