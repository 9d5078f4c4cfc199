# Sensor frontends: IMU (static initialisation), lidar (scan preprocessing); the rest of the
# lidar frontend, camera and tags arrive with their issues. PCL stays private.
find_package(PCL 1.10 REQUIRED COMPONENTS common kdtree search features filters)
tunnelsam_library(frontends
  SOURCES imu/static_initializer.cc lidar/scan_preprocessor.cc lidar/watson.cc
          lidar/knot_fitter.cc
  PUBLIC_DEPS tunnelsam::factors
  PRIVATE_DEPS ${PCL_LIBRARIES})
target_include_directories(tunnelsam_frontends SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(tunnelsam_frontends PRIVATE ${PCL_DEFINITIONS})
