// The chapter-8 benchmark's computations (thesis §8.2-8.4; `tunnelsam benchmark`): the
// tag-based estimate of a flight from its camera images (TagSLAM-compatible, solvers/
// tag_slam, with the rig's calibrated cameras), gravity in the tag map from the level tag
// line (the thesis's laser-levelled tags, §8.1), the tag-map quality metrics of §8.2.1,
// and every estimate in the local frames of a centreline (the tag centreline of §8.3 or an
// estimator's own map). Pure computation; the command runs the estimators and writes files.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "apps/evaluation.h"
#include "core/common/status.h"
#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "core/io/tagslam_io.h"
#include "core/map/knot_chain.h"
#include "frontends/tags/tag_detector.h"
#include "solvers/tag_slam.h"

namespace tunnelsam::app {

struct BenchmarkConfig {
  // The tag-based estimate (TagSLAM's parameters for the rig and the gates).
  double fake_odom_translation_noise = 0.5;  // rig between frames [m]
  double fake_odom_rotation_noise = 0.5;     // [rad]
  double minimum_viewing_angle = 20;         // [deg]
  double minimum_tag_area = 50;              // [px^2]
  double max_subgraph_error = 50;            // TagSLAM's frame gate (0.5 r^2 per factor)
  double pixel_noise = 1;                    // [px]
  double extrinsic_sigma = 1e-4;             // prior on the calibrated camera extrinsics [m], [rad]
  // Tags whose marginal position sigma exceeds both max_tag_sigma and max_tag_sigma_ratio x
  // the median tag's are not part of the reference (a tag seen only from frames that fake
  // odometry alone ties to the rest floats with them), nor are the frames that see only such
  // tags. (The sigmas grow with the distance from the anchor tag: the gauge.)
  double max_tag_sigma = 0.05;     // [m]
  double max_tag_sigma_ratio = 4;  // to the median tag's sigma
  // Gravity from the level tags: the largest plane of tag centres (RANSAC).
  double level_plane_threshold = 0.02;  // inlier distance [m]
  int min_level_tags = 6;

  bool IsValid(std::string* why) const;
  template <class V>
  void Visit(V& v) {
    v("fake_odom_translation_noise", fake_odom_translation_noise,
      "tag estimate: rig motion prior between frames [m]");
    v("fake_odom_rotation_noise", fake_odom_rotation_noise,
      "tag estimate: rig motion prior between frames [rad]");
    v("minimum_viewing_angle", minimum_viewing_angle, "tag estimate: TagSLAM gate [deg]");
    v("minimum_tag_area", minimum_tag_area, "tag estimate: TagSLAM gate [px^2]");
    v("max_subgraph_error", max_subgraph_error, "tag estimate: TagSLAM frame gate");
    v("pixel_noise", pixel_noise, "tag estimate: corner noise [px]");
    v("extrinsic_sigma", extrinsic_sigma, "tag estimate: prior on the camera extrinsics [m, rad]");
    v("max_tag_sigma", max_tag_sigma,
      "tag estimate: tags with a larger position sigma than this and than max_tag_sigma_ratio x "
      "the median (and frames seeing only them) are left out [m]");
    v("max_tag_sigma_ratio", max_tag_sigma_ratio, "tag estimate: see max_tag_sigma");
    v("level_plane_threshold", level_plane_threshold,
      "gravity: inlier distance of the level tag plane [m]");
    v("min_level_tags", min_level_tags, "gravity: fewest tags on the level plane");
  }
};

// One camera image's detections (libapriltag's pixel convention, as TagDetector returns).
struct ImageDetections {
  int cam = 0;
  int64_t t_ns = 0;
  std::vector<TagDetection> detections;
};

// TagSLAM's inputs for the flight: a static body `tunnel` (the tag map, at the identity)
// holding every tag (default_body) with the anchor tag fixed at the identity, a dynamic body
// `rig` (the IMU frame) with fake odometry, the cameras with their calibrated extrinsics
// (T_rig_cam = T_cam_imu^-1, tight prior), one detection array per image (empty ones too:
// TagSLAM synchronises the cameras exactly), corners in TagSLAM's convention. The anchor is
// the largest tag of the earliest image with a tag of at least minimum_tag_area.
Status MakeTagSlamInputs(const std::vector<CameraCalibration>& cameras,
                         const std::vector<ImageDetections>& images, double tag_size,
                         const BenchmarkConfig& config, TagSlamInputs* out, int* anchor_tag);

// The level plane of the tag map (RANSAC, PCL): its unit normal (up: along the inliers' mean
// tag y axis, the tags being mounted upright) and the rotation taking it to +z.
struct LevelPlane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double offset = 0;  // normal . p = offset on the plane
  std::vector<int> tags;
  std::map<int, double> distance;  // signed, of every inlier from the least-squares plane [m]
  Eigen::Matrix3d R_up = Eigen::Matrix3d::Identity();  // gravity-aligned frame <- tag map
};
Status FitLevelPlane(const std::map<int, Pose>& tags, const BenchmarkConfig& config,
                     LevelPlane* out);

// Corner reprojection errors of the accepted detections at the solution, per frame
// (thesis Fig. 8.8).
struct FrameReprojection {
  int64_t t_ns = 0;
  int corners = 0;
  double mean = 0, median = 0, min = 0, max = 0, stddev = 0;  // [px]
};
std::vector<FrameReprojection> ReprojectionPerFrame(const TagSlamInputs& in, const TagSlam& slam,
                                                    double tag_size);

// Adjacent tags of the level line, per side of the centreline, ordered by s (Fig. 8.9);
// neighbours more than 1.5 median spacings apart (a tag missing from the map) are skipped.
struct AdjacentTags {
  int side = 0;  // +1: +A_y side of the centreline, -1: the other
  int id1 = 0, id2 = 0;
  double distance = 0;       // [m]
  double true_distance = 0;  // NaN without ground truth
};
std::vector<AdjacentTags> AdjacentLevelTags(const std::map<int, Pose>& tags,
                                            const std::vector<int>& level, const KnotChain& spine,
                                            const std::map<int, Pose>& truth);

// Series -> (target frame) by a fixed transform.
std::vector<StampedPose> Transformed(const Pose& T, const std::vector<StampedPose>& series);
// 4-DoF alignment (yaw + translation) of `est` onto `ref` over ref's stamps within est's span,
// once more without the pairs farther apart than max(3 x median, 5 cm) after the first;
// false with fewer than 3 common stamps.
bool AlignSeriesFourDof(const std::vector<StampedPose>& est, const std::vector<StampedPose>& ref,
                        Pose* T_ref_est, int* matched = nullptr);

// Differences of local estimates a - b at b's stamps (a interpolated in time; angles
// wrapped), as RMS and mean absolute values [m], [deg].
struct LocalDifference {
  size_t n = 0;
  double y_rms = 0, z_rms = 0, roll_rms = 0, pitch_rms = 0, yaw_rms = 0;
  double y_mean_abs = 0, z_mean_abs = 0;
};
LocalDifference CompareLocal(const std::vector<LocalEstimate>& a,
                             const std::vector<LocalEstimate>& b);

}  // namespace tunnelsam::app
