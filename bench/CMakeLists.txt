# Benchmarks: print tables; never run as tests (docs/benchmarks.md).
add_executable(bench_solve bench_solve.c)
target_link_libraries(bench_solve PRIVATE mocap)
target_compile_options(bench_solve PRIVATE ${MOCAP_WARNINGS})
target_compile_definitions(bench_solve PRIVATE MOCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_executable(bench_accuracy bench_accuracy.c)
target_link_libraries(bench_accuracy PRIVATE mocap)
target_compile_options(bench_accuracy PRIVATE ${MOCAP_WARNINGS})
target_compile_definitions(bench_accuracy PRIVATE MOCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
