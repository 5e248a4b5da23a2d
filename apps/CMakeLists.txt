# The `mocap` command: a dispatcher (mocap.c) and one small app per subcommand.
# Apps use only the public API of libmocap.
add_executable(mocap_app
  mocap.c
  app.c
  cmd_simulate.c
  cmd_inspect.c
  cmd_demo.c
  cmd_solve.c
  solve_job.c solve_report.c solve_uncertainty.c cmd_batch.c batch_input.c
  cmd_check_jacobians.c
  cmd_import.c
  cmd_evaluate.c
  cmd_export.c
  cmd_calibrate.c
  cmd_compare.c)
set_target_properties(mocap_app PROPERTIES OUTPUT_NAME mocap RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
target_link_libraries(mocap_app PRIVATE mocap ${MOCAP_LIBM})
find_package(Threads REQUIRED)  # mocap batch
target_link_libraries(mocap_app PRIVATE Threads::Threads)
target_sources(mocap_app PRIVATE cmd_allan.c cmd_plot.c plot_common.c plot_angles.c plot_stick.c plot_convergence.c)
target_link_libraries(mocap_app PRIVATE PkgConfig::PLPLOT cjson)  # figures; summary.json history
target_compile_definitions(mocap_app PRIVATE
  MOCAP_SOURCE_MODELS_DIR="${PROJECT_SOURCE_DIR}/models"
  MOCAP_INSTALL_MODELS_DIR="${CMAKE_INSTALL_FULL_DATADIR}/mocap/models")
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/mocap/models)
target_compile_options(mocap_app PRIVATE ${MOCAP_WARNINGS})
install(TARGETS mocap_app RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
