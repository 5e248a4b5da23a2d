# The install test (docs/install.md): libmocap installed into a fresh
# prefix, that prefix moved to another path (so that neither the configured
# prefix nor the build and source trees are where the consumer looks), and
# the examples of docs/custom_terms.md (docs/examples/, copied out of the
# source tree) built against it as a pure C project twice: through
# find_package(mocap) and through `pkg-config --static`. Each build runs a
# small solve with Gauss-Newton and with Ceres and checks they agree; the
# moved install's own `mocap` finds its bundled models relative to itself
# and checks the examples' plugin; then all of it again with the source and
# build trees hidden (step 5).
# -DBIN=<build dir> -DSRC=<source dir> -DCC=<C compiler> [-DTMP=<scratch parent>]
if(NOT TMP)
  set(TMP "$ENV{TMPDIR}")
  if(NOT TMP)
    set(TMP /tmp)
  endif()
endif()
string(RANDOM LENGTH 10 tag)
set(WORK ${TMP}/mocap-install-${tag})
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})

function(run what)
  execute_process(COMMAND ${ARGN} WORKING_DIRECTORY ${WORK} RESULT_VARIABLE r OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(r)
    message(FATAL_ERROR "${what} failed (${r}):\n${out}\n${err}")
  endif()
  set(run_out "${out}${err}" PARENT_SCOPE)
endfunction()

# 1. Install, then move the prefix: the path it was installed to is gone.
set(STAGE ${WORK}/stage)
run("cmake --install" ${CMAKE_COMMAND} --install ${BIN} --prefix ${STAGE})
set(PREFIX ${WORK}/moved/prefix)
file(MAKE_DIRECTORY ${WORK}/moved)
file(RENAME ${STAGE} ${PREFIX})
if(EXISTS ${STAGE} OR NOT EXISTS ${PREFIX}/share/mocap/models/lower_body.json)
  message(FATAL_ERROR "the install did not move, or has no share/mocap/models/lower_body.json")
endif()
file(COPY ${SRC}/docs/examples/ DESTINATION ${WORK}/consumer-src)
set(MODEL ${PREFIX}/share/mocap/models/lower_body.json)

# 2. find_package(mocap), a pure C project (project(... C)).
run("configuring the consumer" ${CMAKE_COMMAND} -S ${WORK}/consumer-src -B ${WORK}/cmake-build
    -DCMAKE_PREFIX_PATH=${PREFIX} -DCMAKE_C_COMPILER=${CC} -DCMAKE_BUILD_TYPE=Release)
run("building the consumer" ${CMAKE_COMMAND} --build ${WORK}/cmake-build)
# Nothing of the consumer's build refers to the build or the source tree.
file(GLOB_RECURSE build_files ${WORK}/cmake-build/*.txt ${WORK}/cmake-build/*.make ${WORK}/cmake-build/*.cmake)
foreach(f IN LISTS build_files)
  file(READ ${f} text)
  string(FIND "${text}" "${SRC}/" at_src)
  string(FIND "${text}" "${BIN}/" at_bin)
  if(at_src GREATER -1 OR at_bin GREATER -1)
    message(FATAL_ERROR "${f} refers to the source or build tree")
  endif()
endforeach()
run("the find_package consumer" ${WORK}/cmake-build/solve_both ${MODEL})
message(STATUS "find_package: ${run_out}")

# 3. pkg-config --static: the flags, from the moved prefix.
file(GLOB pcdir ${PREFIX}/lib*/pkgconfig ${PREFIX}/lib/*/pkgconfig)
execute_process(COMMAND ${CMAKE_COMMAND} -E env PKG_CONFIG_PATH=${pcdir} pkg-config --static --cflags --libs mocap
                OUTPUT_VARIABLE flags RESULT_VARIABLE r OUTPUT_STRIP_TRAILING_WHITESPACE)
if(r)
  message(FATAL_ERROR "pkg-config does not find mocap.pc in ${pcdir}")
endif()
message(STATUS "pkg-config --static mocap: ${flags}")
foreach(need -lmocap -lcholmod -lsuitesparseconfig -llapack -lblas -lceres -lglog -lgflags -lstdc++ -lm -lcjson)
  string(FIND " ${flags} " " ${need} " at)
  if(at LESS 0)
    message(FATAL_ERROR "pkg-config --static mocap lacks ${need}: ${flags}")
  endif()
endforeach()
file(REAL_PATH ${PREFIX} real_prefix)
string(FIND "${flags}" "${real_prefix}/" at_prefix)
string(FIND "${flags}" "${SRC}/" at_src)
if(at_prefix LESS 0 OR at_src GREATER -1)
  message(FATAL_ERROR "pkg-config's paths are not those of the moved prefix ${real_prefix}: ${flags}")
endif()
separate_arguments(flag_list UNIX_COMMAND "${flags}")
file(MAKE_DIRECTORY ${WORK}/pc-build)
run("building the pkg-config consumer" ${CC} -std=c11 -O2 ${WORK}/consumer-src/solve_both.c
    ${WORK}/consumer-src/pelvis_height.c ${WORK}/consumer-src/foot_stance.c ${flag_list} -o ${WORK}/pc-build/solve_both)
run("the pkg-config consumer" ${WORK}/pc-build/solve_both ${MODEL})
message(STATUS "pkg-config: ${run_out}")

# ... and without --static (our choice: the static library's dependencies
# are in Libs and Requires, docs/install.md): it links as well.
execute_process(COMMAND ${CMAKE_COMMAND} -E env PKG_CONFIG_PATH=${pcdir} pkg-config --cflags --libs mocap
                OUTPUT_VARIABLE flags RESULT_VARIABLE r OUTPUT_STRIP_TRAILING_WHITESPACE)
separate_arguments(flag_list UNIX_COMMAND "${flags}")
run("building with pkg-config --libs (not --static)" ${CC} -std=c11 -O2 ${WORK}/consumer-src/solve_both.c
    ${WORK}/consumer-src/pelvis_height.c ${WORK}/consumer-src/foot_stance.c ${flag_list} -o ${WORK}/pc-build/solve_both_libs)

# 4. The moved install's mocap: bundled models found relative to the
# executable. probe_moved exists only in the moved prefix, so only that
# lookup can find it; $MOCAP_MODELS is unset.
file(COPY_FILE ${MODEL} ${PREFIX}/share/mocap/models/probe_moved.json)
set(MOCAP ${PREFIX}/bin/mocap)
run("the moved mocap with --body probe_moved" ${CMAKE_COMMAND} -E env --unset=MOCAP_MODELS
    ${MOCAP} check-jacobians --body probe_moved --points 0 -q)
execute_process(COMMAND ${CMAKE_COMMAND} -E env --unset=MOCAP_MODELS ${BIN}/bin/mocap check-jacobians
                --body probe_moved --points 0 -q WORKING_DIRECTORY ${WORK} RESULT_VARIABLE r OUTPUT_QUIET ERROR_QUIET)
if(NOT r)
  message(FATAL_ERROR "the build tree's mocap found probe_moved: the lookup is not relative to the executable")
endif()
# ... and the examples' plugin checked by it, with lower_body.
run("mocap check-jacobians --plugin" ${CMAKE_COMMAND} -E env --unset=MOCAP_MODELS
    ${MOCAP} check-jacobians --body lower_body --points 1 --plugin ${WORK}/cmake-build/libexample_terms.so)
string(FIND "${run_out}" "plugin" at)
if(at LESS 0)
  message(FATAL_ERROR "check-jacobians did not report the plugin's terms:\n${run_out}")
endif()
message(STATUS "${run_out}")

# 5. The same with the source and build trees out of reach: in a private
# mount namespace (`unshare -rm`, no root needed where user namespaces are
# allowed) they are covered by empty tmpfs mounts, the consumer is
# configured, built and run again from the moved prefix alone, through
# find_package and through pkg-config --static, and the moved mocap finds
# lower_body by name. Where no such namespace can be made, the step says so
# and is left out (the checks above still stand).
execute_process(COMMAND unshare -rm true RESULT_VARIABLE no_ns OUTPUT_QUIET ERROR_QUIET)
if(no_ns)
  message(STATUS "hidden trees: no private mount namespace here (unshare -rm failed); step 5 left out")
else()
  set(hide "mount -t tmpfs none '${SRC}'")
  string(FIND "${BIN}/" "${SRC}/" bin_in_src)
  if(NOT bin_in_src EQUAL 0)
    string(APPEND hide " && mount -t tmpfs none '${BIN}'")
  endif()
  file(WRITE ${WORK}/hidden.sh "set -e
${hide}
test ! -e '${SRC}/CMakeLists.txt'
cmake -S '${WORK}/consumer-src' -B '${WORK}/hidden-build' -DCMAKE_PREFIX_PATH='${PREFIX}' -DCMAKE_C_COMPILER='${CC}' -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build '${WORK}/hidden-build' >/dev/null
'${WORK}/hidden-build/solve_both' '${MODEL}'
'${CC}' -std=c11 -O2 '${WORK}/consumer-src/solve_both.c' '${WORK}/consumer-src/pelvis_height.c' '${WORK}/consumer-src/foot_stance.c' $(PKG_CONFIG_PATH='${pcdir}' pkg-config --static --cflags --libs mocap) -o '${WORK}/hidden-pc'
'${WORK}/hidden-pc' '${MODEL}'
env -u MOCAP_MODELS '${MOCAP}' check-jacobians --body lower_body --points 0 -q
echo 'hidden trees: built and solved from the moved prefix alone; lower_body found'
")
  run("the consumer with the source and build trees hidden" unshare -rm sh ${WORK}/hidden.sh)
  message(STATUS "${run_out}")
endif()
file(REMOVE_RECURSE ${WORK})
