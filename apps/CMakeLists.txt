# The `mocap` command: a dispatcher (mocap.c) and one small app per subcommand.
# Apps use only the public API of libmocap.
add_executable(mocap_app
  mocap.c
  app.c
  cmd_simulate.c
  cmd_inspect.c
  cmd_demo.c
  cmd_solve.c
  solve_job.c solve_report.c solver_options.c solve_outputs.c solve_uncertainty.c cmd_batch.c cmd_batch_merge.c batch_input.c
  cmd_check_jacobians.c
  cmd_import.c
  cmd_evaluate.c
  cmd_export.c
  cmd_calibrate.c
  cmd_compare.c)
set_target_properties(mocap_app PROPERTIES OUTPUT_NAME mocap RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
# The whole static library, and its symbols exported, so that a plugin of
# custom terms (`mocap check-jacobians --plugin`, docs/custom_terms.md) finds
# every MOCAP_API function in the executable it is loaded into.
get_target_property(MOCAP_LIB_TYPE mocap TYPE)
if(MOCAP_LIB_TYPE STREQUAL "STATIC_LIBRARY")
  target_link_libraries(mocap_app PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,mocap>" ${MOCAP_LIBM} ${CMAKE_DL_LIBS})
else()
  target_link_libraries(mocap_app PRIVATE mocap ${MOCAP_LIBM} ${CMAKE_DL_LIBS})
endif()
set_target_properties(mocap_app PROPERTIES ENABLE_EXPORTS ON)
find_package(Threads REQUIRED)  # mocap batch
target_link_libraries(mocap_app PRIVATE Threads::Threads)
target_sources(mocap_app PRIVATE cmd_allan.c cmd_plot.c plot_common.c plot_angles.c plot_stick.c plot_convergence.c)
target_link_libraries(mocap_app PRIVATE PkgConfig::PLPLOT cjson)  # figures; summary.json history
# The models relative to the installed executable (app_model_path).
file(RELATIVE_PATH MOCAP_RELATIVE_MODELS_DIR ${CMAKE_INSTALL_FULL_BINDIR} ${CMAKE_INSTALL_FULL_DATADIR}/mocap/models)
target_compile_definitions(mocap_app PRIVATE
  MOCAP_SOURCE_MODELS_DIR="${PROJECT_SOURCE_DIR}/models"
  MOCAP_INSTALL_MODELS_DIR="${CMAKE_INSTALL_FULL_DATADIR}/mocap/models"
  MOCAP_RELATIVE_MODELS_DIR="${MOCAP_RELATIVE_MODELS_DIR}")
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/mocap/models)
target_compile_options(mocap_app PRIVATE ${MOCAP_WARNINGS})
install(TARGETS mocap_app RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
