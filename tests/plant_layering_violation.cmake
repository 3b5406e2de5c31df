# Plants a core header that includes the simulation, runs cmake/check_layering.cmake on it, and
# fails unless the check refused it naming the file and the include.
file(REMOVE_RECURSE "${PLANT_ROOT}")
file(WRITE "${PLANT_ROOT}/include/hfvc/observer/bad.hpp" "#pragma once\n#include \"hfvc/sim/scenario.hpp\"\n")
file(WRITE "${PLANT_ROOT}/src/observer/relative.cpp" "#include \"../sim/scenario.hpp\"\n")  # a relative path too
file(WRITE "${PLANT_ROOT}/src/sim/fine.cpp" "#include \"hfvc/sim/scenario.hpp\"\n")  # sim may include sim
execute_process(COMMAND ${CMAKE_COMMAND} -DROOT=${PLANT_ROOT} -P ${CHECK} RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc EQUAL 0)
  message(FATAL_ERROR "the layering check accepted a core header that includes hfvc/sim")
endif()
if(NOT err MATCHES "include/hfvc/observer/bad.hpp: #include \"hfvc/sim/scenario.hpp\"")
  message(FATAL_ERROR "the layering check did not name the file and the include:\n${err}")
endif()
if(NOT err MATCHES "src/observer/relative.cpp: #include \"../sim/scenario.hpp\"")
  message(FATAL_ERROR "the layering check missed a relative include of the simulation:\n${err}")
endif()
if(err MATCHES "fine.cpp")
  message(FATAL_ERROR "the layering check refused a simulation file:\n${err}")
endif()
file(REMOVE_RECURSE "${PLANT_ROOT}")
