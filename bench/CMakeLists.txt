add_executable(map_bench map_bench.cc)
target_link_libraries(map_bench PRIVATE tunnelsam::core tunnelsam::datasets)
target_include_directories(map_bench PRIVATE ${PROJECT_SOURCE_DIR})
