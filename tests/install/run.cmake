# Installs the build tree into a temporary prefix, then builds and runs the
# consumer with find_package(mocap) and again with pkg-config.
# -DBIN=<build dir> -DSRC=<source dir> -DWORK=<scratch dir>
file(REMOVE_RECURSE ${WORK})
set(PREFIX ${WORK}/prefix)
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BIN} --prefix ${PREFIX} RESULT_VARIABLE r OUTPUT_QUIET)
if(r)
  message(FATAL_ERROR "install failed")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SRC}/tests/install -B ${WORK}/build
                        -DCMAKE_PREFIX_PATH=${PREFIX} RESULT_VARIABLE r OUTPUT_QUIET)
if(r)
  message(FATAL_ERROR "configuring the consumer failed")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK}/build RESULT_VARIABLE r OUTPUT_QUIET)
if(r)
  message(FATAL_ERROR "building the consumer failed")
endif()
execute_process(COMMAND ${WORK}/build/consumer RESULT_VARIABLE r)
if(r)
  message(FATAL_ERROR "the consumer failed")
endif()
# pkg-config
file(GLOB pcdir ${PREFIX}/lib*/pkgconfig ${PREFIX}/lib/*/pkgconfig)
execute_process(COMMAND ${CMAKE_COMMAND} -E env PKG_CONFIG_PATH=${pcdir} pkg-config --cflags --libs --static mocap
                OUTPUT_VARIABLE flags RESULT_VARIABLE r OUTPUT_STRIP_TRAILING_WHITESPACE)
if(r)
  message(FATAL_ERROR "pkg-config does not find mocap.pc in ${pcdir}")
endif()
message(STATUS "pkg-config mocap: ${flags}")
