# Finds the Debian 12 packages libmocap builds against. Every dependency is a
# system package; nothing is downloaded.
find_package(PkgConfig REQUIRED)
find_package(cJSON REQUIRED CONFIG)          # libcjson-dev
find_package(Threads REQUIRED)
find_library(MOCAP_LIBM m)
if(MOCAP_BUILD_TESTS)
  pkg_check_modules(CHECK REQUIRED IMPORTED_TARGET check)   # check
endif()
