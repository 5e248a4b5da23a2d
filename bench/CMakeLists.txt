# Benchmarks: print tables; never run as tests (docs/benchmarks.md).

# One benchmark: its sources, the library, the warnings, and the source tree
# (MOCAP_SOURCE_DIR) where it finds the bundled models and data.
function(mocap_bench name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE mocap ${MOCAP_LIBM})
  target_compile_options(${name} PRIVATE ${MOCAP_WARNINGS})
  target_compile_definitions(${name} PRIVATE MOCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endfunction()

foreach(b bench_solve bench_accuracy bench_ceres bench_leakage bench_parsers bench_unseen bench_broad
          bench_nostill bench_knee)
  mocap_bench(${b} ${b}.c)
endforeach()
# The posterior uncertainty's calibration and cost (it reuses the app's
# request and writer, apps/solve_uncertainty.c).
mocap_bench(bench_uncertainty bench_uncertainty.c ${PROJECT_SOURCE_DIR}/apps/solve_uncertainty.c)
target_include_directories(bench_uncertainty PRIVATE ${PROJECT_SOURCE_DIR}/apps)

# The figure of docs/scale.md from the measured table bench/scaling.tsv.
add_executable(plot_scaling plot_scaling.c)
target_link_libraries(plot_scaling PRIVATE PkgConfig::PLPLOT ${MOCAP_LIBM})
target_compile_options(plot_scaling PRIVATE ${MOCAP_WARNINGS})
