find_package(GTest 1.12 REQUIRED CONFIG)
include(GoogleTest)

add_library(hfvc_test_support INTERFACE)
target_include_directories(hfvc_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(hfvc_test_support INTERFACE HFVC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(hfvc_test_support INTERFACE hfvc GTest::gtest GTest::gtest_main)

# Core tests link only the core library (hfvc): they test the chain as a user's loop links it.
set(HFVC_CORE_TESTS
  test_model
  test_observer
  test_estimator
  test_frame
  test_controller
  test_contact_stiffness
  test_supervisor
  test_pipeline
  test_params
  test_realtime
  test_fuzz
)
# Simulation tests: the plant, the scenario loader, the runner and the output folder.
set(HFVC_SIM_TESTS
  test_plant
  test_experiments
  test_scenario_fuzz
  test_result_dir
  test_proprioceptive
)
foreach(t IN LISTS HFVC_CORE_TESTS HFVC_SIM_TESTS)
  add_executable(${t} ${t}.cpp)
  if(t IN_LIST HFVC_CORE_TESTS)
    target_link_libraries(${t} PRIVATE hfvc_test_support)
  else()
    target_link_libraries(${t} PRIVATE hfvc_test_support hfvc_sim)
  endif()
  gtest_discover_tests(${t} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endforeach()

# The layering check fires on a planted violation (a core header including the simulation).
add_test(NAME layering_check_catches_a_violation
         COMMAND ${CMAKE_COMMAND} -DPLANT_ROOT=${CMAKE_BINARY_DIR}/layering_violation
                 -DCHECK=${PROJECT_SOURCE_DIR}/cmake/check_layering.cmake -P ${CMAKE_CURRENT_SOURCE_DIR}/plant_layering_violation.cmake)
add_test(NAME layering_check_passes_on_the_sources
         COMMAND ${CMAKE_COMMAND} -DROOT=${PROJECT_SOURCE_DIR} -P ${PROJECT_SOURCE_DIR}/cmake/check_layering.cmake)

# docs/parameters.md is generated from the scenario schema and must not go stale.
add_test(NAME docs_parameters_current
         COMMAND ${PROJECT_SOURCE_DIR}/scripts/gen_params_doc.sh --check $<TARGET_FILE:hfvc_cli>)

# The short fault matrix (experiments/faults.yaml, rows marked short); the README command runs
# all rows and regenerates docs/safety.md.
add_test(NAME fault_matrix_short
         COMMAND ${HFVC_PYTHON} ${PROJECT_SOURCE_DIR}/scripts/fault_matrix.py $<TARGET_FILE:hfvc_cli>
                 ${CMAKE_BINARY_DIR}/fault_matrix_short --short)
set_tests_properties(fault_matrix_short PROPERTIES TIMEOUT 600)

# The acceptance bounds over 20 seed triples: every shipped realistic experiment, the stiff
# hand, and experiments 1 and 2 with fused (scripts/seed_sweep.py; the main job prints the same table).
add_test(NAME seed_robustness
         COMMAND ${HFVC_PYTHON} ${PROJECT_SOURCE_DIR}/scripts/seed_sweep.py --seeds 20 --workers 2)
set_tests_properties(seed_robustness PROPERTIES TIMEOUT 900)

# The installed CMake package: cmake --install, then examples/downstream built against it with
# find_package(hfvc CONFIG) and run.
add_test(NAME downstream_package COMMAND ${PROJECT_SOURCE_DIR}/scripts/test_downstream.sh ${CMAKE_BINARY_DIR})
set_tests_properties(downstream_package PROPERTIES TIMEOUT 600)

# The closed-loop example runs to completion and exits 0 (it engaged and held still at the end).
add_test(NAME example_closed_loop COMMAND $<TARGET_FILE:example_closed_loop> ${PROJECT_SOURCE_DIR}/models/lwr4.urdf)

# The Python bindings (installed into .venv by scripts/setup.sh) against the CLI and the C++ stages.
add_test(NAME pytest_bindings
         COMMAND ${HFVC_PYTHON} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/python)
set_tests_properties(pytest_bindings PROPERTIES
                     ENVIRONMENT "HFVC_CLI=$<TARGET_FILE:hfvc_cli>;HFVC_LOCALIZATION_STUDY=$<TARGET_FILE:hfvc_localization_study>"
                     TIMEOUT 600)

# The video of a run (hfvc run --video, hfvc render): a short run of experiment 1 rendered offscreen
# (MuJoCo on Mesa's EGL) and encoded (ffmpeg), then decoded and checked (tests/video/test_video.py).
add_test(NAME video_render
         COMMAND ${HFVC_PYTHON} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/video)
set_tests_properties(video_render PROPERTIES ENVIRONMENT "HFVC_CLI=$<TARGET_FILE:hfvc_cli>" TIMEOUT 600)

# Monte Carlo sweeps on Ray (hfvc sweep): SWEEP.yaml checks, sampling, failure isolation, timeouts,
# resumption, Ctrl-C, the output folder's rules, exact replay, and a 20-sample sweep of experiment 1
# on 2 local workers whose report is rendered in headless Chromium (tests/sweep/test_sweep.py).
add_test(NAME sweep
         COMMAND ${HFVC_PYTHON} -m pytest -q -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/sweep)
set_tests_properties(sweep PROPERTIES ENVIRONMENT "HFVC_CLI=$<TARGET_FILE:hfvc_cli>" TIMEOUT 900)

# The Franka bridge over libfranka (pylibfranka) against franky-sim, a libfranka-protocol FR3
# simulator run as a subprocess on a loopback address (tests/franka/test_franka_bridge.py). The
# simulator runs in lockstep (it waits for each command), so the machine's load cannot decide the
# outcome; the test still runs alone (RUN_SERIAL), since the bridge's own cycle deadline
# (franka.max_cycle_time) is wall-clock.
add_test(NAME franka_bridge
         COMMAND ${HFVC_PYTHON} -m pytest -q -s -p no:cacheprovider ${PROJECT_SOURCE_DIR}/tests/franka)
set_tests_properties(franka_bridge PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
