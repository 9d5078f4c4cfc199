# Synthetic penstock flights (scene, trajectory, sensors); depends on core only.
tunnelsam_library(datasets
  SOURCES analytic_spine.cc tunnel_renderer.cc trajectory.cc imu_simulator.cc
  PUBLIC_DEPS tunnelsam::core)
