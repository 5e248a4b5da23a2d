# MocapPkgConfig.cmake: mocap.pc for any install prefix (cmake --install
# --prefix P, or a copied prefix). The prefix is found relative to the .pc
# file itself (${pcfiledir}, pkg-config 0.27+ and pkgconf), and the static
# library's dependencies are listed as -l flags: CHOLMOD, SuiteSparse_config,
# LAPACK, BLAS, Ceres with glog and gflags, the C++ runtime, libm and OpenMP
# (docs/install.md).

# Turns library paths or names into linker flags: /x/liby.so -> -ly (and -L/x
# when /x is not a directory the compiler searches anyway).
function(mocap_pc_link_flags out)
  set(flags "")
  foreach(lib IN LISTS ARGN)
    if(lib MATCHES "^-")
      list(APPEND flags "${lib}")
    elseif(IS_ABSOLUTE "${lib}")
      get_filename_component(dir "${lib}" DIRECTORY)
      get_filename_component(name "${lib}" NAME_WE)
      string(REGEX REPLACE "^lib" "" name "${name}")
      list(FIND CMAKE_C_IMPLICIT_LINK_DIRECTORIES "${dir}" known)
      if(known LESS 0)
        list(APPEND flags "-L${dir}")
      endif()
      list(APPEND flags "-l${name}")
    elseif(lib)
      list(APPEND flags "-l${lib}")
    endif()
  endforeach()
  list(REMOVE_DUPLICATES flags)
  string(REPLACE ";" " " flags "${flags}")
  set(${out} "${flags}" PARENT_SCOPE)
endfunction()

# prefix relative to <prefix>/<libdir>/pkgconfig: one ".." per component.
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}")
  set(MOCAP_PC_PREFIX "${CMAKE_INSTALL_PREFIX}")
else()
  string(REGEX REPLACE "[^/]+" ".." up "${CMAKE_INSTALL_LIBDIR}/pkgconfig")
  set(MOCAP_PC_PREFIX "\${pcfiledir}/${up}")
endif()

# Ceres's own libraries (the Debian package is shared and links glog and
# gflags; a consumer that links it statically needs them named).
mocap_pc_link_flags(MOCAP_PC_DEPS ceres glog gflags ${MOCAP_CHOLMOD} ${MOCAP_SUITESPARSECONFIG}
                    ${LAPACK_LIBRARIES} ${BLAS_LIBRARIES} ${MOCAP_CXX_RUNTIME} m)
if(MOCAP_PC_OPENMP)
  string(APPEND MOCAP_PC_DEPS " ${MOCAP_PC_OPENMP}")
endif()
get_target_property(MOCAP_PC_TYPE mocap TYPE)
if(MOCAP_PC_TYPE STREQUAL "STATIC_LIBRARY")
  # Our choice: libmocap is a static library, so `pkg-config --libs mocap`
  # without --static must link too; its dependencies go into Libs and
  # Requires.
  set(MOCAP_PC_LIBS "${MOCAP_PC_DEPS}")
  set(MOCAP_PC_LIBS_PRIVATE "")
  set(MOCAP_PC_REQUIRES "libcjson")
  set(MOCAP_PC_REQUIRES_PRIVATE "")
else()
  set(MOCAP_PC_LIBS "")
  set(MOCAP_PC_LIBS_PRIVATE "${MOCAP_PC_DEPS}")
  set(MOCAP_PC_REQUIRES "")
  set(MOCAP_PC_REQUIRES_PRIVATE "libcjson")
endif()
configure_file(${PROJECT_SOURCE_DIR}/cmake/mocap.pc.in ${CMAKE_CURRENT_BINARY_DIR}/mocap.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/mocap.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
