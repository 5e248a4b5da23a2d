# The library. Sources are grouped by module; see docs/architecture.md for
# which module may include which.
set(MOCAP_SOURCES
  src/core/status.c
  src/core/quat.c
  src/core/vec3.c
  src/core/util.c
  src/core/alloc.c
  src/core/names.c
  src/io/atomic.c
  src/io/reader.c
  src/io/json.c
  src/io/body.c
  src/io/body_save.c
  src/io/table.c
  src/io/recording.c
  src/io/recording_write.c
  src/io/import_xsens.c
  src/io/import_mapping.c
  src/io/import_align.c
  src/io/bvh.c
  src/io/opensim_sto.c
  src/io/opensim_mot.c
  src/preint/preint.c
  src/preint/chain.c
  src/preint/deltas.c
  src/problem/problem.c
  src/problem/check.c
  src/solvers/gn/layout.c
  src/solvers/gn/backend.c
  src/solvers/gn/policy.c
  src/solvers/gn/linesearch.c
  src/solvers/gn/gn.c
  src/solvers/gn/dense.c
  src/solvers/gn/kkt_cholmod.c
  src/solvers/gn/kkt_pattern.c
  src/solvers/gn/riccati/structure.c
  src/solvers/gn/riccati/tree.c
  src/solvers/gn/riccati/assemble.c
  src/solvers/gn/riccati/local_dense.c
  src/solvers/gn/riccati/local_tree.c
  src/solvers/gn/riccati/local_kkt.c
  src/solvers/gn/riccati/recursion.c
  src/solvers/gn/riccati/partition.c
  src/solvers/gn/riccati/marginals.c
  src/solvers/gn/marginals.c
  src/solvers/ceres/bridge.cc
  src/solvers/ceres/constrained.c
  src/estimator/noise.c
  src/estimator/estimator.c
  src/estimator/angle_std.c
  src/estimator/initial_point.c
  src/estimator/filter_start.c
  src/estimator/model_terms.c
  src/estimator/motion_priors.c
  src/estimator/self_calibration.c
  src/estimator/blocks.c
  src/detect/detect.c
  src/detect/still.c
  src/detect/stance.c
  src/detect/faults.c
  src/terms/dynamics.c
  src/terms/placement.c
  src/terms/hinge.c
  src/terms/priors.c
  src/terms/mean_acc.c
  src/terms/joint.c
  src/terms/rel_ori.c
  src/terms/magnetometer.c
  src/terms/acc_prior.c
  src/terms/rotation_error.c
  src/sim/rng.c
  src/sim/gait.c
  src/sim/plan.c
  src/sim/feet.c
  src/sim/pose.c
  src/sim/legacy.c
  src/sim/mount.c
  src/sim/device.c
  src/sim/sim.c
  src/sim/write.c
  src/eval/angles.c
  src/eval/anatomy.c
  src/eval/compare.c
  src/eval/evaluate.c
  src/eval/inclination.c
  src/filter/lowpass.c
  src/filter/orientation_filter.c
  src/filter/smoother.c
  src/calib/seel.c
  src/calib/calib.c
  src/calib/headings.c
  src/calib/plausibility.c
  src/calib/signs.c
  src/calib/rigid.c
  src/calib/quiet.c
  src/eval/allan.c
)
add_library(mocap ${MOCAP_SOURCES})
add_library(mocap::mocap ALIAS mocap)
set_target_properties(mocap PROPERTIES
  C_VISIBILITY_PRESET hidden
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}
  POSITION_INDEPENDENT_CODE ON)
target_compile_definitions(mocap PRIVATE MOCAP_BUILDING_LIBRARY)
target_compile_options(mocap PRIVATE ${MOCAP_WARNINGS})
target_include_directories(mocap
  PUBLIC  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
          $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src ${MOCAP_SUITESPARSE_INCLUDE})
# The C++ runtime of the Ceres bridge (bridge.cc), named so that a pure C
# consumer of the static library links it (its linker driver is the C one):
# the C++ compiler's implicit libraries that the C compiler does not add.
set(MOCAP_CXX_RUNTIME ${CMAKE_CXX_IMPLICIT_LINK_LIBRARIES})
list(REMOVE_ITEM MOCAP_CXX_RUNTIME ${CMAKE_C_IMPLICIT_LINK_LIBRARIES} m)
list(REMOVE_DUPLICATES MOCAP_CXX_RUNTIME)
target_link_libraries(mocap PRIVATE Ceres::ceres cjson ${MOCAP_CHOLMOD} ${MOCAP_SUITESPARSECONFIG} ${LAPACK_LIBRARIES} ${BLAS_LIBRARIES} ${MOCAP_CXX_RUNTIME} ${MOCAP_LIBM})
# The Riccati back end's two parts run in OpenMP threads (partition.c), so
# that an OpenMP BLAS stays single-threaded inside them.
find_package(OpenMP COMPONENTS C)
set(MOCAP_PC_OPENMP "")
if(OpenMP_C_FOUND)
  target_link_libraries(mocap PRIVATE OpenMP::OpenMP_C)
  set(MOCAP_PC_OPENMP "${OpenMP_C_FLAGS}")
endif()

install(TARGETS mocap EXPORT mocapTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/mocap DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT mocapTargets NAMESPACE mocap:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mocap)
include(CMakePackageConfigHelpers)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/mocapConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/mocapConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mocap)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/mocapConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/mocapConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/mocapConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mocap)
include(MocapPkgConfig)
