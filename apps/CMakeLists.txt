# Two binaries (apps/main.cc): `tunnelsam` serves the tag SLAM without PCL and OpenCV's image
# codecs and hands every other command line to `tunnelsam-full`.
add_library(tunnelsam_tags_app_lib STATIC cmd_tagslam.cc app_util.cc)
target_link_libraries(tunnelsam_tags_app_lib PUBLIC tunnelsam::core tunnelsam::solvers_tags
  yaml-cpp CLI11::CLI11 spdlog::spdlog nlohmann_json::nlohmann_json)
target_link_libraries(tunnelsam_tags_app_lib PRIVATE OpenMP::OpenMP_CXX)
target_include_directories(tunnelsam_tags_app_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(tunnelsam_tags_app_lib PRIVATE
  TUNNELSAM_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")

add_library(tunnelsam_app_lib STATIC config_yaml.cc cmd_info.cc cmd_simulate.cc cmd_imu.cc
  cmd_fit.cc cmd_evaluate.cc cmd_odometry.cc cmd_tags.cc cmd_benchmark.cc benchmark.cc evaluation.cc)
target_link_libraries(tunnelsam_app_lib PUBLIC tunnelsam_tags_app_lib tunnelsam::core
  tunnelsam::datasets tunnelsam::solvers tunnelsam::frontends)
find_package(PCL 1.10 REQUIRED COMPONENTS common sample_consensus segmentation)
target_link_libraries(tunnelsam_app_lib PRIVATE ${PCL_LIBRARIES})
target_include_directories(tunnelsam_app_lib SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(tunnelsam_app_lib PRIVATE ${PCL_DEFINITIONS})

add_executable(tunnelsam-full main_full.cc)
target_link_libraries(tunnelsam-full PRIVATE tunnelsam_app_lib ${PCL_LIBRARIES})  # PCL's console level
target_include_directories(tunnelsam-full SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(tunnelsam-full PRIVATE TUNNELSAM_VERSION="${PROJECT_VERSION}")
add_executable(tunnelsam main.cc)
target_link_libraries(tunnelsam PRIVATE tunnelsam_tags_app_lib)
target_compile_definitions(tunnelsam PRIVATE TUNNELSAM_VERSION="${PROJECT_VERSION}")
add_dependencies(tunnelsam tunnelsam-full)  # runs it
install(TARGETS tunnelsam tunnelsam-full RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
