// TagSLAM's input files (issue 7; ../shared/docs/TAGSLAM.md): tagslam.yaml (parameters,
// bodies with their tags or boards and priors, measurements, id remaps, squash), cameras.yaml
// (Kalibr-like intrinsics read by ReadCameraChain, plus TagSLAM's tagtopic, rig_body and the
// per-frame extrinsic "wiggle" sigmas) and camera_poses.yaml (T_rig_cam per camera with a 6x6
// square-root information matrix R). Poses in TagSLAM's YAML: position {x, y, z},
// rotation {x, y, z} as a rotation vector (axis * angle, rad), R column-major in GTSAM's
// Pose3 tangent order [rotation, translation].
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "core/geometry/se3.h"
#include "core/io/calibration.h"
#include "core/io/ros_bag.h"

namespace tunnelsam {

struct TagslamCamera {
  CameraCalibration calibration;  // name, model (intrinsics fixed in TagSLAM)
  std::string rostopic, tagtopic, rig_body;
  double wiggle_rotation = 0, wiggle_translation = 0;  // sigmas; <= 1e-5 means rigid
};

// A pose with its square-root information (6x6, [rotation, translation]); R all zero means
// "no information" (not given).
struct TagslamPose {
  Pose T;
  Eigen::Matrix<double, 6, 6> sqrt_information = Eigen::Matrix<double, 6, 6>::Zero();
};

struct TagslamCameraPose {
  std::string camera;
  std::optional<TagslamPose> T_rig_cam;  // absent: the extrinsic is to be calibrated
};

// A pose prior: T with per-axis sigmas (position [m], rotation [rad]); zero sigmas when the
// YAML gives none (the body's defaults apply then).
struct TagslamPosePrior {
  Pose T;
  Eigen::Vector3d position_noise = Eigen::Vector3d::Zero();
  Eigen::Vector3d rotation_noise = Eigen::Vector3d::Zero();
};

struct TagslamTag {
  int id = -1;
  int bits = 6;     // family bits (6: tag36h11)
  double size = 0;  // 0: the body's default_tag_size
  std::optional<TagslamPosePrior> pose;
};

struct TagslamBoard {  // a regular grid of tags (type: board)
  int tag_start_id = 0, tag_bits = 6, tag_rows = 0, tag_columns = 0;
  double tag_size = 0, tag_spacing = 0, tag_rotation_noise = 0, tag_position_noise = 0;
};

struct TagslamBody {
  std::string name, type = "simple";  // simple | board
  bool is_static = true;
  double default_tag_size = 0;
  int max_hamming_distance = -1;  // -1: not given
  std::optional<TagslamPosePrior> pose;
  std::vector<TagslamTag> tags;
  std::optional<TagslamBoard> board;
  std::vector<int> ignore_tags;
  std::optional<double> override_tag_position_noise, override_tag_rotation_noise;
  std::optional<double> fake_odom_translation_noise, fake_odom_rotation_noise;
  std::string odom_topic, odom_frame_id;
  std::optional<Pose> T_body_odom;  // the odometry frame in the body
  // odom_translation_noise, odom_rotation_noise, odom_acceleration, ... as given.
  std::vector<std::pair<std::string, double>> odom_parameters;
};

struct TagslamDistance {  // |corner1 of tag1 - corner2 of tag2| = distance
  std::string name;
  int tag1 = -1, tag2 = -1, corner1 = 0, corner2 = 0;
  double distance = 0, noise = 0;
};
struct TagslamCoordinate {  // corner of tag . direction = length
  std::string name;
  int tag = -1, corner = 0;
  double length = 0, noise = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
};
struct TagslamPlane {  // tag centres . direction = distance (every plane listed is used)
  std::string name;
  std::vector<int> tags;
  double distance = 0, noise = 0;
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
};
struct TagslamRemap {  // detections of `id` in [start, end] (on `camera`, or all) are remap_id
  int id = -1, remap_id = -1;
  std::string camera;
  int64_t start_ns = 0, end_ns = 0;
};
struct TagslamSquash {  // detections of `tags` at `t_ns` are dropped
  int64_t t_ns = 0;
  std::vector<int> tags;
};

struct TagslamConfig {
  // tagslam_parameters (the ones the gates and the solve use; others as given).
  std::string optimizer_mode = "fast";
  double minimum_viewing_angle = 0, pixel_noise = 1, max_subgraph_error = 0;
  double subgraph_abs_prior_position_noise = 0, subgraph_abs_prior_rotation_noise = 0;
  double minimum_tag_area = 0;
  int max_num_incremental_opt = 0;
  bool use_approximate_sync = false, amnesia = false, warn_unknown_tags = true;
  int sync_queue_size = 100;  // per-topic queue of the approximate sync (TagSLAM's default)
  double body_default_position_noise = 0, body_default_rotation_noise = 0;
  std::string default_body;
  std::vector<TagslamBody> bodies;
  std::vector<TagslamDistance> distances;
  std::vector<TagslamCoordinate> coordinates;
  std::vector<TagslamPlane> planes;
  std::vector<TagslamRemap> remaps;
  std::vector<TagslamSquash> squash;
};

// Errors name the file and line; keys TagSLAM's files use that are not read are warnings.
Status ReadTagslamConfig(const std::string& path, TagslamConfig* out,
                         std::vector<std::string>* warnings = nullptr);
// "1527206556.891942748" (or a number) -> ns without losing digits to a double.
Status ParseTimeNs(const std::string& text, int64_t* ns);

Status ReadTagslamCameras(const std::string& path, std::vector<TagslamCamera>* out,
                          std::vector<std::string>* warnings = nullptr);
Status ReadTagslamCameraPoses(const std::string& path, std::vector<TagslamCameraPose>* out,
                              std::vector<std::string>* warnings = nullptr);
Status WriteTagslamCameraPoses(const std::string& path,
                               const std::vector<TagslamCameraPose>& poses);

// A whole TagSLAM case and solutions in its terms (used by solvers/tag_slam and the CLI).
struct TagSlamInputs {
  std::string dir;
  TagslamConfig config;
  std::vector<TagslamCamera> cameras;
  std::vector<TagslamCameraPose> camera_poses;
  BagContents bag;
};
// dir/tagslam.yaml, cameras.yaml, camera_poses.yaml, tag_detections.bag(.bz2).
Status LoadTagslamCase(const std::string& dir, TagSlamInputs* out);

// Poses by name: what a solve produces and what TagSLAM's reference.bag holds.
struct TagSlamSolution {
  std::map<std::string, Pose> static_bodies;                      // T_map_body
  std::map<std::string, std::map<int64_t, Pose>> dynamic_bodies;  // t_ns -> T_map_body
  std::map<int, Pose> tags;                                       // T_body_tag
  std::map<std::string, Pose> cameras;                            // T_rig_cam
  std::map<std::string, std::map<int64_t, Pose>> camera_frames;   // per-frame T_rig_cam
};
// TagSLAM's out.bag / reference.bag: /tagslam/odom/body_<name> per frame and the final /tf
// (map->body, body->tag_<id>, rig->cam).
Status SolutionFromReferenceBag(const BagContents& ref, const TagSlamInputs& in,
                                TagSlamSolution* out);

// solution.csv: kind,name,t_ns,px,py,pz,qx,qy,qz,qw (kind: static | dynamic | tag | camera |
// camera_frame; t_ns 0 where not per frame), exact to the nanosecond and 1e-12.
Status WriteTagSlamSolution(const std::string& path, const TagSlamSolution& s);
Status ReadTagSlamSolution(const std::string& path, TagSlamSolution* s);

}  // namespace tunnelsam
