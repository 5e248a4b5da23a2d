# A small consumer built against an installed libmocap (the install test).
cmake_minimum_required(VERSION 3.18)
project(mocap_consumer C)
find_package(mocap REQUIRED CONFIG)
add_executable(consumer consumer.c)
target_link_libraries(consumer PRIVATE mocap::mocap)
