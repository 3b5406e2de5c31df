cmake_minimum_required(VERSION 3.22)
project(hfvc VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(HFVC_BUILD_TESTS "Build the GoogleTest suite" ON)
option(HFVC_BUILD_PYTHON "Build the Python module (python/, via scikit-build-core: pyproject.toml)" OFF)
if(HFVC_BUILD_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)  # the static libraries go into a shared module
  find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
  # under pip the cmeel prefix and MuJoCo come from the same environment's packages
  if(NOT HFVC_MUJOCO_DIR)
    execute_process(COMMAND ${Python_EXECUTABLE} -c "import mujoco, os; print(os.path.dirname(mujoco.__file__))"
                    OUTPUT_VARIABLE HFVC_MUJOCO_DIR OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
  endif()
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import sysconfig; print(sysconfig.get_paths()['purelib'])"
                  OUTPUT_VARIABLE _hfvc_purelib OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
  list(APPEND CMAKE_PREFIX_PATH "${_hfvc_purelib}/cmeel.prefix")
endif()
option(HFVC_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

# Pinocchio (and the Eigen, Boost, urdfdom it needs) come from the PyPI cmeel prefix:
# scripts/setup.sh passes it as CMAKE_PREFIX_PATH.
find_package(pinocchio 4.1.0 REQUIRED CONFIG)
# urdfdom's error reports, turned into exceptions by RobotModel::fromUrdf (from the same prefix)
find_package(console_bridge 1.0 REQUIRED CONFIG)

if(HFVC_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  # Eigen assumes malloc is not 16-byte aligned under ASan (__SANITIZE_ADDRESS__) and switches
  # to its own aligned allocator, while the prebuilt libpinocchio (no ASan) uses plain malloc:
  # memory allocated on one side and freed on the other is then a false heap-buffer-overflow.
  # glibc's and ASan's malloc both return 16-byte aligned blocks, so keep Eigen's normal path.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

add_library(hfvc
  src/model/robot_model.cpp
  src/observer/residual_observer.cpp
  src/observer/gravity_fit.cpp
  src/estimator/force_estimator.cpp
  src/frame/task_frame.cpp
  src/controller/contact_stiffness.cpp
  src/controller/hybrid_controller.cpp
  src/supervisor/supervisor.cpp
  src/localization/contact_localizer.cpp
  src/localization/proprioceptive_localizer.cpp
  src/localization/grid_kernel.cpp
  src/common/params.cpp
  src/pipeline.cpp
)
add_library(hfvc::hfvc ALIAS hfvc)
# Layering, checked before the core compiles: no core header or source includes sim/, plant/,
# MuJoCo, yaml-cpp or nlohmann-json (cmake/check_layering.cmake, docs/conventions.md#layering).
file(GLOB_RECURSE _hfvc_core_files CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/include/hfvc/*" "${CMAKE_CURRENT_SOURCE_DIR}/src/*")
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/hfvc_layering.stamp
                   COMMAND ${CMAKE_COMMAND} -DROOT=${CMAKE_CURRENT_SOURCE_DIR}
                           -DSTAMP=${CMAKE_CURRENT_BINARY_DIR}/hfvc_layering.stamp -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/check_layering.cmake
                   DEPENDS ${_hfvc_core_files} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/check_layering.cmake
                   COMMENT "Checking that the core library includes no simulation code")
add_custom_target(hfvc_layering DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/hfvc_layering.stamp)
add_dependencies(hfvc hfvc_layering)
target_include_directories(hfvc PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(hfvc PUBLIC pinocchio::pinocchio_default pinocchio::pinocchio_parsers console_bridge::console_bridge)
# -Wno-maybe-uninitialized: GCC 12 false positive inside Eigen's fixed-size JacobiSVD.
target_compile_options(hfvc PRIVATE -Wall -Wextra -Wpedantic -Wno-maybe-uninitialized)
# The localizer's grid kernel: without -fno-trapping-math GCC keeps its selects as branches and
# does not vectorize it; the option changes no value (src/localization/grid_kernel.cpp).
set_source_files_properties(src/localization/grid_kernel.cpp PROPERTIES COMPILE_OPTIONS -fno-trapping-math)

# ---- simulation: MuJoCo plant, human partner, depth camera, experiment runner ----
# MuJoCo's C API comes from the PyPI `mujoco` wheel (scripts/setup.sh passes its folder).
set(HFVC_MUJOCO_DIR "" CACHE PATH "Folder of the mujoco Python package (include/, libmujoco.so.*)")
file(GLOB _hfvc_mujoco_lib "${HFVC_MUJOCO_DIR}/libmujoco.so.*")
if(NOT _hfvc_mujoco_lib)
  message(FATAL_ERROR "MuJoCo library not found in HFVC_MUJOCO_DIR='${HFVC_MUJOCO_DIR}' (run scripts/setup.sh)")
endif()
list(GET _hfvc_mujoco_lib 0 _hfvc_mujoco_lib)
add_library(mujoco::mujoco SHARED IMPORTED)
set_target_properties(mujoco::mujoco PROPERTIES
  IMPORTED_LOCATION "${_hfvc_mujoco_lib}"
  INTERFACE_INCLUDE_DIRECTORIES "${HFVC_MUJOCO_DIR}/include")
find_package(yaml-cpp 0.8 REQUIRED CONFIG)
find_package(nlohmann_json 3.11 REQUIRED CONFIG)  # Debian: nlohmann-json3-dev

add_library(hfvc_sim
  src/plant/mujoco_plant.cpp
  src/sim/human_partner.cpp
  src/sim/depth_camera.cpp
  src/sim/scenario.cpp
  src/sim/log.cpp
  src/sim/experiment.cpp
  src/sim/result_dir.cpp
  src/sim/contact_sampler.cpp
)
target_include_directories(hfvc_sim PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(hfvc_sim PUBLIC hfvc mujoco::mujoco yaml-cpp::yaml-cpp PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(hfvc_sim PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)

set(HFVC_PYTHON "" CACHE FILEPATH "Python of the project's .venv (for plots)")
add_executable(hfvc_cli apps/hfvc_cli.cpp)
set_target_properties(hfvc_cli PROPERTIES OUTPUT_NAME hfvc)
target_link_libraries(hfvc_cli PRIVATE hfvc_sim)
target_compile_definitions(hfvc_cli PRIVATE HFVC_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}" HFVC_PYTHON="${HFVC_PYTHON}")
# The camera-free localizer's accuracy study (scripts/localization_study.py).
add_executable(hfvc_localization_study apps/hfvc_localization_study.cpp)
target_link_libraries(hfvc_localization_study PRIVATE hfvc_sim)
target_compile_definitions(hfvc_localization_study PRIVATE HFVC_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

if(HFVC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# ---- install: the real-time library (hfvc::hfvc) as a CMake package ----
# The simulation (MuJoCo plant, scenarios) is not installed: it is the project's test bench.
# Downstream: find_package(hfvc CONFIG REQUIRED) and link hfvc::hfvc (examples/downstream/).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
if(NOT SKBUILD)
install(TARGETS hfvc EXPORT hfvcTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY include/hfvc DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        PATTERN "plant" EXCLUDE PATTERN "sim" EXCLUDE)
install(EXPORT hfvcTargets NAMESPACE hfvc:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hfvc)
configure_package_config_file(cmake/hfvcConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/hfvcConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hfvc)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/hfvcConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/hfvcConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/hfvcConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hfvc)
endif()

# ---- Python module (python/src/hfvc_module.cpp), installed by pip into the hfvc package ----
if(HFVC_BUILD_PYTHON)
  execute_process(COMMAND ${Python_EXECUTABLE} -m nanobind --cmake_dir
                  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
  find_package(nanobind CONFIG REQUIRED)
  nanobind_add_module(_hfvc python/src/hfvc_module.cpp)
  target_link_libraries(_hfvc PRIVATE hfvc_sim)
  target_compile_definitions(_hfvc PRIVATE HFVC_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  # libmujoco and Pinocchio's shared libraries stay in the environment's packages
  get_filename_component(_hfvc_pin_lib "${_hfvc_purelib}/cmeel.prefix/lib" ABSOLUTE)
  set_target_properties(_hfvc PROPERTIES INSTALL_RPATH "${HFVC_MUJOCO_DIR};${_hfvc_pin_lib}")
  install(TARGETS _hfvc LIBRARY DESTINATION hfvc COMPONENT python)
endif()

option(HFVC_BUILD_BENCH "Build the Google Benchmark suite (bench/)" ON)
if(HFVC_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# ---- examples (examples/README.md) ----
add_executable(example_closed_loop examples/closed_loop.cpp)
target_link_libraries(example_closed_loop PRIVATE hfvc_sim)
set_target_properties(example_closed_loop PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/examples)
