# Synthetic penstock flights (scene, trajectory, sensors); depends on core only.
tunnelsam_library(datasets
  SOURCES analytic_spine.cc camera_renderer.cc trajectory.cc imu_simulator.cc scene.cc lidar_simulator.cc simulator.cc
  PUBLIC_DEPS tunnelsam::sensor_data
  PRIVATE_DEPS apriltag apriltag-utils)
find_package(Threads REQUIRED)
target_link_libraries(tunnelsam_datasets PRIVATE Threads::Threads)
# The built-in sensor rigs, for `tunnelsam simulate` from the build tree and when installed.
target_compile_definitions(tunnelsam_datasets PRIVATE
  TUNNELSAM_RIG_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/rigs"
  TUNNELSAM_RIG_INSTALL_DIR="${CMAKE_INSTALL_FULL_DATADIR}/tunnelsam/rigs")
install(DIRECTORY rigs/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tunnelsam/rigs)
