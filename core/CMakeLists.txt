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
    io/point_cloud.cc
    io/image.cc
    io/map_io.cc
    io/dataset.cc
    io/tag_poses.cc
    io/tagslam_io.cc
    io/ros_bag.cc
    imu/preintegration.cc
  PUBLIC_DEPS Eigen3::Eigen Ceres::ceres
  PRIVATE_DEPS ${PCL_LIBRARIES} opencv_core opencv_imgproc opencv_imgcodecs yaml-cpp
               nlohmann_json::nlohmann_json ${TUNNELSAM_ROSBAG_LIBRARIES})
target_include_directories(tunnelsam_core SYSTEM PRIVATE ${PCL_INCLUDE_DIRS}
                           ${TUNNELSAM_ROSBAG_INCLUDE_DIRS})
target_compile_definitions(tunnelsam_core PRIVATE ${PCL_DEFINITIONS})
