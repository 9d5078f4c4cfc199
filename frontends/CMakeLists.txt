# Sensor frontends: IMU (static initialisation), lidar (scan preprocessing, knot fitting,
# end walls) with PCL, and AprilTags (libapriltag detection, single-view poses with OpenCV's
# calib3d). The tag part is its own library without PCL so that the tag SLAM binary does not
# load it (see core/CMakeLists.txt). PCL, OpenCV and libapriltag stay private.
tunnelsam_library(frontends_tags NO_HEADERS
  SOURCES tags/tag_detector.cc tags/tag_view_pose.cc
  PUBLIC_DEPS tunnelsam::factors
  PRIVATE_DEPS apriltag opencv_core opencv_calib3d)

find_package(PCL 1.10 REQUIRED COMPONENTS common kdtree search features filters sample_consensus segmentation)
tunnelsam_library(frontends
  SOURCES imu/static_initializer.cc lidar/scan_preprocessor.cc lidar/watson.cc
          lidar/knot_fitter.cc lidar/end_wall.cc
  PUBLIC_DEPS tunnelsam::frontends_tags tunnelsam::sensor_data
  PRIVATE_DEPS ${PCL_LIBRARIES})
target_include_directories(tunnelsam_frontends SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(tunnelsam_frontends PRIVATE ${PCL_DEFINITIONS})
