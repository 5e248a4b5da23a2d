# Finds the Debian 12 packages libmocap builds against. Every dependency is a
# system package; nothing is downloaded.
find_package(PkgConfig REQUIRED)
find_package(cJSON REQUIRED CONFIG)          # libcjson-dev
find_package(Threads REQUIRED)
find_library(MOCAP_LIBM m)
if(MOCAP_BUILD_TESTS)
  pkg_check_modules(CHECK REQUIRED IMPORTED_TARGET check)   # check
endif()
# CHOLMOD (libsuitesparse-dev): the Gauss-Newton solver's general sparse KKT
# back end. The header is included as <suitesparse/cholmod.h>.
find_library(MOCAP_CHOLMOD cholmod REQUIRED)
find_library(MOCAP_SUITESPARSECONFIG suitesparseconfig REQUIRED)
find_path(MOCAP_SUITESPARSE_INCLUDE suitesparse/cholmod.h REQUIRED)
# Dense kernels of the structured Gauss-Newton back end (Fortran BLAS/LAPACK
# interface: the packaged ATLAS or reference implementation).
find_package(BLAS REQUIRED)
find_package(LAPACK REQUIRED)
# Ceres Solver 2.1 (libceres-dev, with glog and gflags): the second solver
# back end, behind the one C++ file src/solvers/ceres/bridge.cc.
find_package(Ceres REQUIRED)
# PLplot (libplplot-dev, cairo drivers from plplot-driver-cairo): the figures
# of `mocap plot` and `mocap allan --plot`. Only the mocap executable links
# it; the library does not depend on it.
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot)
