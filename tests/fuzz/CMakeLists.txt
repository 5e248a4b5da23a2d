# libFuzzer harnesses, one per parser (docs/hardening.md). Built only with
# -DMOCAP_FUZZ=ON and clang (scripts/setup.sh installs it when asked); every
# harness is registered as the CTest test fuzz_<name>: a short run of
# MOCAP_FUZZ_SMOKE_RUNS executions on its seeds and regression inputs.
# scripts/fuzz.sh NAME SECONDS runs one for longer.
set(MOCAP_FUZZ_HARNESSES body recording recording_body table noise mapping bvh mtmanager dot manifest sto)
set(MOCAP_FUZZ_SMOKE_RUNS 20000 CACHE STRING "Executions of each harness in the fuzz_* CTest tests")

add_library(mocap_fuzzutil STATIC fuzz_util.c fuzz_recording_common.c fuzz_import_common.c)
target_link_libraries(mocap_fuzzutil PUBLIC mocap ${MOCAP_LIBM})
target_include_directories(mocap_fuzzutil PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(mocap_fuzzutil PRIVATE ${MOCAP_WARNINGS})

foreach(h IN LISTS MOCAP_FUZZ_HARNESSES)
  add_executable(fuzz_${h} fuzz_${h}.c)
  target_link_libraries(fuzz_${h} PRIVATE mocap_fuzzutil)
  target_compile_options(fuzz_${h} PRIVATE ${MOCAP_WARNINGS})
  target_compile_definitions(fuzz_${h} PRIVATE MOCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer)
  add_test(NAME fuzz_${h} COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/smoke.sh $<TARGET_FILE:fuzz_${h}> ${h}
           ${MOCAP_FUZZ_SMOKE_RUNS})
  set_tests_properties(fuzz_${h} PROPERTIES TIMEOUT 600
                       ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
endforeach()
# The manifest reader is the apps' (apps/batch_input.c).
target_sources(fuzz_manifest PRIVATE ${PROJECT_SOURCE_DIR}/apps/batch_input.c ${PROJECT_SOURCE_DIR}/apps/app.c)
target_include_directories(fuzz_manifest PRIVATE ${PROJECT_SOURCE_DIR}/apps)
target_compile_definitions(fuzz_manifest PRIVATE MOCAP_SOURCE_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
