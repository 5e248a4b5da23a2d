# libmocap: magnetometer-free inertial motion capture as one sparse MAP problem.
cmake_minimum_required(VERSION 3.18)
project(libmocap VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
# -O3 with debug information: measured 10 % faster solves than -O2 (docs/benchmarks.md).
set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O3 -g -DNDEBUG" CACHE STRING "C flags of RelWithDebInfo" FORCE)
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O3 -g -DNDEBUG" CACHE STRING "C++ flags of RelWithDebInfo" FORCE)

option(MOCAP_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(MOCAP_BUILD_TESTS "Build the Check test suite" ON)
option(MOCAP_BUILD_BENCH "Build the benchmarks in bench/" ON)
option(MOCAP_WERROR "Treat warnings as errors" OFF)
option(MOCAP_BUILD_APPS "Build the mocap command" ON)
# The libFuzzer harnesses of tests/fuzz (docs/hardening.md): clang only,
# everything built with ASan + UBSan and libFuzzer's coverage. Configure a
# build of its own: -DMOCAP_FUZZ=ON -DCMAKE_C_COMPILER=clang
# -DCMAKE_CXX_COMPILER=clang++ (scripts/fuzz.sh does).
option(MOCAP_FUZZ "Build the libFuzzer harnesses (needs clang)" OFF)
# Code for the build machine's processor (-march=native). The library is
# strict C11, so the compiler contracts no floating-point expressions into
# FMAs and results do not depend on this; binaries may not run on an older
# processor, so turn it off to build for distribution.
option(MOCAP_NATIVE "Optimise for the build machine's processor" ON)

set(MOCAP_WARNINGS -Wall -Wextra)
if(MOCAP_WERROR)
  list(APPEND MOCAP_WARNINGS -Werror)
endif()
if(MOCAP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(MOCAP_FUZZ)
  if(NOT CMAKE_C_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "MOCAP_FUZZ needs clang: -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

if(MOCAP_NATIVE)
  include(CheckCCompilerFlag)
  check_c_compiler_flag(-march=native MOCAP_HAVE_MARCH_NATIVE)
  if(MOCAP_HAVE_MARCH_NATIVE)
    # C only: the Ceres bridge must see Eigen with the alignment the packaged
    # Ceres library was built with.
    add_compile_options($<$<COMPILE_LANGUAGE:C>:-march=native>)
  endif()
endif()

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(MocapDependencies)

add_subdirectory(libmocap)
if(MOCAP_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(MOCAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MOCAP_FUZZ)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()
if(MOCAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
