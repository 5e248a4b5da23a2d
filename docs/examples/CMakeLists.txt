# The examples of docs/custom_terms.md, built against an INSTALLED libmocap
# (the install test, tests/install/run.cmake, builds them this way):
#   cmake -S docs/examples -B ex -DCMAKE_PREFIX_PATH=<prefix> && cmake --build ex
# A pure C project: find_package(mocap) carries the C++ runtime and every
# other library the static libmocap needs.
cmake_minimum_required(VERSION 3.18)
project(mocap_custom_terms C)
find_package(mocap REQUIRED CONFIG)

add_executable(solve_both solve_both.c pelvis_height.c foot_stance.c)
target_link_libraries(solve_both PRIVATE mocap::mocap)

# The same terms as a plugin of `mocap check-jacobians --plugin`. It does not
# link libmocap: the mocap command it is loaded into provides the API.
add_library(example_terms MODULE plugin.c pelvis_height.c foot_stance.c)
target_include_directories(example_terms PRIVATE $<TARGET_PROPERTY:mocap::mocap,INTERFACE_INCLUDE_DIRECTORIES>)
