# One Check suite per module (tests/test_<module>.c), each registered in CTest.
# Tests that need ../shared/data report themselves skipped when it is absent
# (tu_skip, exit 77 = SKIP_RETURN_CODE), never passed.
set(MOCAP_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "The shared folder with real data")

add_library(mocap_testutil STATIC test_util.c)
target_include_directories(mocap_testutil PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mocap_testutil PUBLIC mocap PkgConfig::CHECK ${MOCAP_LIBM})
target_compile_options(mocap_testutil PRIVATE ${MOCAP_WARNINGS})
target_compile_definitions(mocap_testutil PUBLIC
  MOCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  MOCAP_SHARED_DIR="${MOCAP_SHARED_DIR}"
  MOCAP_BINARY_DIR="${PROJECT_BINARY_DIR}"
  MOCAP_APP="$<TARGET_FILE:mocap_app>")

# The small test problems of tprob.h (test terms with known Jacobians).
add_library(mocap_testprob STATIC tprob.c)
target_include_directories(mocap_testprob PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mocap_testprob PUBLIC mocap PkgConfig::CHECK ${MOCAP_LIBM})
target_compile_options(mocap_testprob PRIVATE ${MOCAP_WARNINGS})

set(MOCAP_TEST_MODULES core body table recording preint sim sim_device sim_knee angles terms hinge problem kkt riccati apps gn gn_policy estimator estimator_calibration estimator_blocks detect custom_term ceres import evaluate calib calib_unseen batch allan plot deltas filter outputs hardening cli_flags opensim solve_outputs marginals)
foreach(m IN LISTS MOCAP_TEST_MODULES)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/test_${m}.c)
    add_executable(test_${m} test_${m}.c)
    target_link_libraries(test_${m} PRIVATE mocap_testutil)
    # Tests may use the library's internal headers (white-box).
    target_include_directories(test_${m} PRIVATE ${PROJECT_SOURCE_DIR}/libmocap/src)
    target_compile_options(test_${m} PRIVATE ${MOCAP_WARNINGS})
    add_test(NAME ${m} COMMAND test_${m})
    # OpenBLAS and CHOLMOD single-threaded, as mocap solve and batch run them
    # (an OpenMP OpenBLAS would otherwise thread each call; the gn's threads
    # are its own, docs/solver.md "Threads").
    set_tests_properties(${m} PROPERTIES TIMEOUT 300 ENVIRONMENT "CK_DEFAULT_TIMEOUT=240;OMP_NUM_THREADS=1" SKIP_RETURN_CODE 77)
  endif()
endforeach()
# The test cases that need ../shared/data (tagged "shared") run as tests of
# their own, which CTest reports as skipped (not passed) when the data are
# absent; the rest of each suite runs without them.
foreach(m calib evaluate import recording)
  set_property(TEST ${m} APPEND PROPERTY ENVIRONMENT "CK_EXCLUDE_TAGS=shared")
  add_test(NAME ${m}_shared COMMAND test_${m})
  set_tests_properties(${m}_shared PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77
                       ENVIRONMENT "CK_DEFAULT_TIMEOUT=240;CK_INCLUDE_TAGS=shared")
endforeach()
foreach(t test_problem test_kkt test_riccati test_gn test_gn_policy test_marginals)
  if(TARGET ${t})
    target_link_libraries(${t} PRIVATE mocap_testprob)
  endif()
endforeach()
# The examples' plugin of custom terms (docs/custom_terms.md), one without
# the registration function and one whose registration fails, for `mocap check-jacobians --plugin`
# (test_estimator_blocks.c). They do not link libmocap: mocap provides it.
add_library(test_plugin_terms MODULE ${PROJECT_SOURCE_DIR}/docs/examples/plugin.c
            ${PROJECT_SOURCE_DIR}/docs/examples/pelvis_height.c ${PROJECT_SOURCE_DIR}/docs/examples/foot_stance.c)
add_library(test_plugin_nosym MODULE plugin_bad.c)
add_library(test_plugin_fails MODULE plugin_bad.c)
target_compile_definitions(test_plugin_fails PRIVATE PLUGIN_FAILS)
foreach(t test_plugin_terms test_plugin_nosym test_plugin_fails)
  target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR}/libmocap/include)
  target_compile_options(${t} PRIVATE ${MOCAP_WARNINGS})
endforeach()
if(TARGET test_estimator_blocks)
  add_dependencies(test_estimator_blocks mocap_app test_plugin_terms test_plugin_nosym test_plugin_fails)
  target_compile_definitions(test_estimator_blocks PRIVATE PLUGIN_TERMS="$<TARGET_FILE:test_plugin_terms>"
    PLUGIN_NOSYM="$<TARGET_FILE:test_plugin_nosym>" PLUGIN_FAILS="$<TARGET_FILE:test_plugin_fails>")
endif()
# cli_flags runs ~170 short mocap processes: 1 min, 3.5 min under ASan.
set_tests_properties(cli_flags PROPERTIES TIMEOUT 600)
# Only the app smoke tests need the mocap executable built first.
foreach(t test_cli_flags test_apps test_gn test_gn_policy test_estimator test_estimator_calibration test_detect test_ceres test_import test_evaluate test_calib test_calib_unseen test_batch test_allan test_plot test_deltas test_outputs test_hardening test_opensim test_solve_outputs test_marginals)
  if(TARGET ${t})
    add_dependencies(${t} mocap_app)
  endif()
endforeach()

# The real trial end to end (issue 5): import, calibrate, solve, evaluate; the
# knee flexion RMSE must beat Xsens MVN's. Skipped without ../shared/data.
add_test(NAME real_s02 COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/real_s02_check.sh $<TARGET_FILE:mocap_app>
         ${CMAKE_CURRENT_BINARY_DIR}/real_s02)
set_tests_properties(real_s02 PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77
                     ENVIRONMENT "DATA=${MOCAP_SHARED_DIR}/data/neura-sparse-s02-walk1")

# The same trial cut to begin 12 s in, mid-walk (issue 11: a real recording
# that does not start still).
add_test(NAME real_s02_moving_start COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/real_s02_check.sh $<TARGET_FILE:mocap_app>
         ${CMAKE_CURRENT_BINARY_DIR}/real_s02_moving_start 12)
set_tests_properties(real_s02_moving_start PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77
                     ENVIRONMENT "DATA=${MOCAP_SHARED_DIR}/data/neura-sparse-s02-walk1")
# ... and also cut after 8 s: a clip of walk with no still phase at all
# (calibrated from the quietest window, docs/calibration.md).
add_test(NAME real_s02_no_still COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/real_s02_check.sh $<TARGET_FILE:mocap_app>
         ${CMAKE_CURRENT_BINARY_DIR}/real_s02_no_still 12 8)
set_tests_properties(real_s02_no_still PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77
                     ENVIRONMENT "DATA=${MOCAP_SHARED_DIR}/data/neura-sparse-s02-walk1")

# The solver's size rules (issue 12): no file in src/solvers/gn/ over 700
# lines, no function over 150.
add_test(NAME gn_sizes COMMAND ${PROJECT_SOURCE_DIR}/scripts/check_sizes.sh ${PROJECT_SOURCE_DIR}/libmocap/src/solvers/gn)

# Every allocation of the library through its allocator (docs/hardening.md):
# the calls scripts/alloc_sweep.py would rename, and its own self-test.
find_program(MOCAP_PYTHON3 python3)
if(MOCAP_PYTHON3)
  add_test(NAME alloc_sweep COMMAND sh -c "'${MOCAP_PYTHON3}' '${PROJECT_SOURCE_DIR}/scripts/alloc_sweep.py' --check && '${MOCAP_PYTHON3}' '${PROJECT_SOURCE_DIR}/scripts/alloc_sweep.py' --self-test")
endif()

# The install test (tests/install/run.cmake): install into a scratch prefix, move
# it, and build the docs/examples consumer against it (not in a sanitizer
# build, whose static library needs the sanitizer runtime).
if(NOT MOCAP_SANITIZE)
add_test(NAME install COMMAND ${CMAKE_COMMAND} -DBIN=${PROJECT_BINARY_DIR} -DSRC=${PROJECT_SOURCE_DIR}
         -DCC=${CMAKE_C_COMPILER} -P ${CMAKE_CURRENT_SOURCE_DIR}/install/run.cmake)
set_tests_properties(install PROPERTIES TIMEOUT 300)
endif()

# The cluster recipe of docs/batch.md: 3 shards through GNU parallel, merged.
add_test(NAME batch_shards COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/batch_shards.sh $<TARGET_FILE:mocap_app>)
set_tests_properties(batch_shards PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)

# Every allocation failed in turn (docs/hardening.md). It runs the solve job
# of the apps too (one batch row), so it compiles their shared sources.
add_executable(test_oom test_oom.c ${PROJECT_SOURCE_DIR}/apps/app.c ${PROJECT_SOURCE_DIR}/apps/solve_job.c ${PROJECT_SOURCE_DIR}/apps/solver_options.c
               ${PROJECT_SOURCE_DIR}/apps/solve_report.c ${PROJECT_SOURCE_DIR}/apps/solve_outputs.c ${PROJECT_SOURCE_DIR}/apps/solve_uncertainty.c ${PROJECT_SOURCE_DIR}/apps/batch_input.c)
target_include_directories(test_oom PRIVATE ${PROJECT_SOURCE_DIR}/apps)
target_link_libraries(test_oom PRIVATE mocap_testutil)
target_compile_options(test_oom PRIVATE ${MOCAP_WARNINGS})
# Registered in the sanitizer build (LeakSanitizer checks after every
# injected failure there); in a normal build run build/tests/test_oom by
# hand. About 3 min of CPU (169 s measured); the timeout leaves room for a loaded machine
# (824 s wall at a load average of 7 to 14 on 2 cores, docs/hardening.md).
if(MOCAP_SANITIZE)
  add_test(NAME oom COMMAND test_oom)
  set_tests_properties(oom PROPERTIES TIMEOUT 1800 ENVIRONMENT "CK_DEFAULT_TIMEOUT=900;OMP_NUM_THREADS=1")
endif()

# The single-sensor target on the real BROAD trials (issue 11, item 5; the
# benchmark bench/bench_broad.c built as a test, since benches are not built
# everywhere): libmocap's MAP inclination RMSE at or below its own filter's
# and <= 1 deg on each trial. Skipped (exit 77) without ../shared/data/broad.
add_executable(broad_check ${PROJECT_SOURCE_DIR}/bench/bench_broad.c)
target_link_libraries(broad_check PRIVATE mocap ${MOCAP_LIBM})
target_compile_options(broad_check PRIVATE ${MOCAP_WARNINGS})
target_compile_definitions(broad_check PRIVATE MOCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_test(NAME broad COMMAND broad_check --check --data ${MOCAP_SHARED_DIR}/data/broad)
set_tests_properties(broad PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
