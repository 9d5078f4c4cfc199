add_library(tunnelsam_app_lib STATIC config_yaml.cc cmd_info.cc cmd_simulate.cc cmd_imu.cc
  cmd_fit.cc cmd_evaluate.cc cmd_odometry.cc cmd_tags.cc cmd_benchmark.cc benchmark.cc evaluation.cc app_util.cc)
target_link_libraries(tunnelsam_app_lib PUBLIC tunnelsam::core tunnelsam::datasets
  tunnelsam::solvers tunnelsam::frontends yaml-cpp CLI11::CLI11 spdlog::spdlog
  nlohmann_json::nlohmann_json)
# OpenMP only for omp_set_max_active_levels (ConfigureProcess: CHOLMOD on one thread).
target_link_libraries(tunnelsam_app_lib PRIVATE OpenMP::OpenMP_CXX)
target_include_directories(tunnelsam_app_lib PUBLIC ${PROJECT_SOURCE_DIR})
# The benchmark's level-plane RANSAC (pcl::SACSegmentation).
find_package(PCL 1.10 REQUIRED COMPONENTS common sample_consensus segmentation)
target_link_libraries(tunnelsam_app_lib PRIVATE ${PCL_LIBRARIES})
target_include_directories(tunnelsam_app_lib SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(tunnelsam_app_lib PRIVATE ${PCL_DEFINITIONS})
# evaluate's plotting script (scripts/plot_evaluation.py) from the source tree.
target_compile_definitions(tunnelsam_app_lib PRIVATE
  TUNNELSAM_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")

add_executable(tunnelsam main.cc)
target_link_libraries(tunnelsam PRIVATE tunnelsam_app_lib)
target_compile_definitions(tunnelsam PRIVATE TUNNELSAM_VERSION="${PROJECT_VERSION}")
install(TARGETS tunnelsam RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
