# Sensor frontends: IMU (static initialisation); lidar, camera and tags arrive with their
# issues.
tunnelsam_library(frontends
  SOURCES imu/static_initializer.cc
  PUBLIC_DEPS tunnelsam::factors)
