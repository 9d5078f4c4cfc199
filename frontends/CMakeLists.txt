# Sensor frontends: IMU (static initialisation), lidar (scan preprocessing, knot fitting),
# AprilTag detection (libapriltag); the camera frontend arrives with its issue. PCL and
# libapriltag stay private.
find_package(PCL 1.10 REQUIRED COMPONENTS common kdtree search features filters sample_consensus segmentation)
tunnelsam_library(frontends
  SOURCES imu/static_initializer.cc lidar/scan_preprocessor.cc lidar/watson.cc
          lidar/knot_fitter.cc lidar/end_wall.cc tags/tag_detector.cc tags/tag_view_pose.cc
  PUBLIC_DEPS tunnelsam::factors
  PRIVATE_DEPS ${PCL_LIBRARIES} apriltag opencv_core opencv_calib3d)
target_include_directories(tunnelsam_frontends SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(tunnelsam_frontends PRIVATE ${PCL_DEFINITIONS})
