# A tiny downstream project: proves find_package(tunnelsam) works from an install prefix.
cmake_minimum_required(VERSION 3.16)
project(tunnelsam_consumer CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(tunnelsam REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE tunnelsam::core)
