# Two libraries: tunnelsam_core (geometry, maps, cameras, IMU, calibration, TagSLAM files and
# ROS bags) links no PCL and no OpenCV, so that the tag SLAM binary starts in ~0.04 s instead
# of ~0.37 s (the dynamic loader's relocations of the ~170 libraries behind pcl_io and
# opencv_imgcodecs: GDAL, GDCM, VTK, ...). tunnelsam_sensor_data reads and writes point
# clouds, images and datasets with them.
tunnelsam_library(core
  SOURCES
    common/status.cc
    common/progress.cc
    geometry/so3.cc
    geometry/se3.cc
    geometry/s2.cc
    geometry/manifolds.cc
    map/knot_chain.cc
    map/tag_centreline.cc
    camera/camera_model.cc
    io/csv.cc
    io/yaml_util.cc
    io/calibration.cc
    io/map_io.cc
    io/tag_poses.cc
    io/tagslam_io.cc
    io/ros_bag.cc
    io/approximate_sync.cc
    imu/preintegration.cc
  PUBLIC_DEPS Eigen3::Eigen Ceres::ceres
  PRIVATE_DEPS yaml-cpp nlohmann_json::nlohmann_json ${TUNNELSAM_ROSBAG_LIBRARIES})
target_include_directories(tunnelsam_core SYSTEM PRIVATE ${TUNNELSAM_ROSBAG_INCLUDE_DIRS})

tunnelsam_library(sensor_data NO_HEADERS
  SOURCES io/point_cloud.cc io/image.cc io/dataset.cc
  PUBLIC_DEPS tunnelsam::core
  PRIVATE_DEPS ${PCL_LIBRARIES} opencv_core opencv_imgproc opencv_imgcodecs yaml-cpp)
target_include_directories(tunnelsam_sensor_data SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(tunnelsam_sensor_data PRIVATE ${PCL_DEFINITIONS})
