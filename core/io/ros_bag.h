// ROS1 bags of TagSLAM's inputs and outputs (issue 7), read through Debian's
// librosbag-storage (no ROS install; its headers stay in ros_bag.cc): per-camera
// `apriltag_msgs/ApriltagArrayStamped` detections, `nav_msgs/Odometry` (inputs and
// TagSLAM's /tagslam/odom/body_* results) and `tf2_msgs/TFMessage` or `tf/tfMessage` (TagSLAM's
// final /tf). A whole-file bzip2 bag (`*.bag.bz2`, as tagslam_test ships them) is decompressed to a
// temporary file first. Messages of other types are counted and skipped; a payload that
// does not parse as its declared type is an error naming the file, topic and message. The
// library reads out of bounds on a corrupt index (a segfault on one changed byte), so the bag
// is read in a forked child process that passes the contents back (ros_bag.cc): a crash
// there is an error naming the file. On an error `out` is left empty.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"

namespace tunnelsam {

struct BagTag {
  int id = -1, hamming = 0, border = 0, bits = 0;
  std::string family;
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  std::array<Eigen::Vector2d, 4> corners;  // image coordinates (z of the ROS points dropped)
};

struct BagTagArray {
  std::string topic, frame_id;
  int64_t stamp_ns = 0;  // header stamp
  int64_t sequence = 0;  // position in the bag's time order over all topics (arrival order)
  std::vector<BagTag> tags;
};

struct BagOdometry {
  std::string topic, frame_id, child_frame_id;
  int64_t stamp_ns = 0;
  int64_t sequence = 0;  // as BagTagArray::sequence
  Pose pose;             // T_frame_child
  Eigen::Matrix<double, 6, 6> pose_covariance = Eigen::Matrix<double, 6, 6>::Zero();  // as stored
  Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero();  // linear, angular
};

struct BagTransform {
  std::string topic, frame_id, child_frame_id;
  int64_t stamp_ns = 0;
  Pose T;  // T_frame_child
};

struct BagContents {
  std::vector<BagTagArray> tag_arrays;
  std::vector<BagOdometry> odometry;
  std::vector<BagTransform> transforms;
  std::map<std::string, int> skipped_by_type;  // other message types
};

Status ReadRosBag(const std::string& path, BagContents* out);

// A whole-file bzip2 stream `src` decompressed into the file `dst` (what ReadRosBag does with
// a `.bz2` bag; also for tests that edit a shipped bag).
Status Bunzip2(const std::string& src, const std::string& dst);

}  // namespace tunnelsam
